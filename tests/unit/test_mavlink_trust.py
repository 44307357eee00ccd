"""The companion's MAVLink link trusts one autopilot: its system id, its address, its key.

Real UDP on loopback with pymavlink frames: a fake autopilot on another source address
with the same system id, a flood from 20,000 source ports, unsigned and badly signed frames.
"""

from __future__ import annotations

import os
import socket
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pydantic import ValidationError

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.autopilot import make_autopilot
from companion.autopilot.interface import FlightMode
from companion.autopilot.mavlink_driver import MavlinkDriver
from companion.autopilot.udp_link import PinnedUdp
from companion.config import AutopilotConfig
from swarm_common.mavlink_signing import datagram_parser, new_signing, read_key

PX4_OFFBOARD = 6 << 16
PX4_HOLD = (4 << 16) | (3 << 24)  # AUTO.LOITER
KEY = bytes(range(1, 33))


class _Autopilot:
    """MAVLink frames from (sysid, 1) out of its own UDP socket; it also reads what the
    driver sends it (verifying signatures when it has the key)."""

    def __init__(self, port: int, sysid: int, key: bytes | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", port)
        self.mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.signing = new_signing(key, link_id=0)
        self.mav.signing = self.signing

    def send(self, msg: mav.MAVLink_message) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def heartbeat(self, custom_mode: int = PX4_OFFBOARD, armed: bool = True) -> None:
        base = 1 | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        self.send(mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, base, custom_mode, 4, 3))

    def position(self, lat: float, lon: float) -> None:
        self.send(
            mav.MAVLink_global_position_int_message(
                0, int(lat * 1e7), int(lon * 1e7), 498000, 10000, 0, 0, 0, 0
            )
        )

    def received(self) -> list[mav.MAVLink_message]:
        out = []
        while True:
            try:
                data = self.sock.recv(4096)
            except BlockingIOError:
                return out
            out += datagram_parser(self.signing).parse_buffer(data) or []

    def close(self) -> None:
        self.sock.close()


def _driver(vehicle: int | None = 0, **kw: object) -> tuple[MavlinkDriver, int]:
    d = MavlinkDriver(AutopilotConfig(url="udpin:127.0.0.1:0", **kw), vehicle=vehicle)  # type: ignore[arg-type]
    d.open()
    return d, int(d.conn.port.getsockname()[1])


def _poll_until(d: MavlinkDriver, cond: Callable[[], bool], timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        d.poll()
        if cond():
            return True
        time.sleep(0.005)
    return False


def _settle(d: MavlinkDriver, seconds: float = 0.1) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        d.poll()
        time.sleep(0.005)


def test_a_fake_autopilot_with_the_same_system_id_never_moves_the_vehicle() -> None:
    d, port = _driver(vehicle=0)  # vehicle 0: autopilot system 1
    real, fake = _Autopilot(port, 1), _Autopilot(port, 1)
    try:
        real.heartbeat()
        real.position(47.0, 8.0)
        assert _poll_until(d, lambda: d.telemetry.lat == 47.0)
        assert d.counters["peer_pinned"] == 1
        for _ in range(20):  # positions 7 m off, and the vehicle in HOLD
            fake.position(47.0 + 7e-5, 8.0)
            fake.heartbeat(PX4_HOLD)
        _settle(d)
        assert d.telemetry.lat == 47.0 and d.telemetry.mode is FlightMode.OFFBOARD
        assert d.counters["foreign_datagrams"] == 40
        d.send_velocity(1.0, 0.0, 0.0)
        time.sleep(0.05)
        assert fake.received() == []  # nothing ever goes to the stranger
        got = [m.get_type() for m in real.received()]
        assert "SET_POSITION_TARGET_LOCAL_NED" in got
    finally:
        real.close(), fake.close(), d.close()


def test_the_system_id_comes_from_the_vehicle_id_and_a_first_heard_impostor_loses() -> None:
    d, port = _driver(vehicle=2)  # autopilot system 3
    fake, real = _Autopilot(port, 1), _Autopilot(port, 3)
    try:
        fake.heartbeat(PX4_HOLD)  # heard first, but not system 3
        fake.position(10.0, 10.0)
        _settle(d)
        assert d.target == 3 and d.conn.peer is None and d.counters["other_system"] == 1
        real.heartbeat()
        real.position(47.0, 8.0)
        assert _poll_until(d, lambda: d.telemetry.lat == 47.0)
        assert d.telemetry.mode is FlightMode.OFFBOARD
        assert d.conn.peer == real.sock.getsockname()
    finally:
        real.close(), fake.close(), d.close()
    explicit = MavlinkDriver(AutopilotConfig(system_id=9), vehicle=2)
    assert explicit.target == 9


def test_positions_before_the_heartbeat_pins_the_address_are_ignored() -> None:
    d, port = _driver(vehicle=0)
    fake, real = _Autopilot(port, 1), _Autopilot(port, 1)
    try:
        fake.position(10.0, 10.0)  # the right system id, but no heartbeat has placed it
        _settle(d)
        assert d.counters["before_pin"] == 1 and d.telemetry.lat != 10.0
    finally:
        real.close(), fake.close(), d.close()


def test_a_silent_peer_is_let_go_and_a_restarted_autopilot_found_again() -> None:
    d, port = _driver(vehicle=0, link_timeout=0.2)
    old, new = _Autopilot(port, 1), _Autopilot(port, 1)
    try:
        old.heartbeat()
        assert _poll_until(d, lambda: d.conn.peer is not None)
        old.close()
        new.heartbeat(PX4_HOLD)  # from a new port: ignored while the old one is pinned
        _settle(d, 0.05)
        assert d.telemetry.mode is FlightMode.OFFBOARD
        time.sleep(0.25)
        _settle(d, 0.02)
        assert d.counters["peer_unpinned"] == 1 and d.conn.peer is None
        new.heartbeat(PX4_HOLD)
        assert _poll_until(d, lambda: d.telemetry.mode is FlightMode.HOLD)
        assert d.conn.peer == new.sock.getsockname()
    finally:
        new.close(), d.close()


def test_after_a_freeze_of_ours_the_backlog_keeps_the_autopilot_pinned() -> None:
    """Frozen longer than ``link_timeout`` while the autopilot went on sending: its waiting
    datagrams say it is there, so the pin holds and a stranger heard in the gap stays one."""
    d, port = _driver(vehicle=0, link_timeout=0.2)
    real, stranger = _Autopilot(port, 1), _Autopilot(port, 1)
    try:
        real.heartbeat()
        assert _poll_until(d, lambda: d.conn.peer is not None)
        time.sleep(0.25)  # our freeze: no poll
        stranger.heartbeat(PX4_HOLD)  # first in the backlog
        real.heartbeat()
        d.poll()
        assert d.counters["peer_unpinned"] == 0
        assert d.conn.peer == real.sock.getsockname() and d.connected
        assert d.telemetry.mode is FlightMode.OFFBOARD and d.counters["foreign_datagrams"] == 1
    finally:
        real.close(), stranger.close(), d.close()


def _median_poll_ms(d: MavlinkDriver, n: int = 50) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        d.poll()
        times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times)


def test_a_flood_from_20000_source_ports_costs_little_and_leaves_nothing() -> None:
    d, port = _driver(vehicle=0)
    real = _Autopilot(port, 1)
    frame = mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 1, PX4_HOLD, 4, 3).pack(
        mav.MAVLink(None, srcSystem=1, srcComponent=1)
    )
    try:
        real.heartbeat()
        assert _poll_until(d, lambda: d.conn.peer is not None)
        before = _median_poll_ms(d)
        sent, t0 = 0, time.monotonic()
        for _ in range(200):  # 200 batches of 100 sockets, one datagram each: bounded
            socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(100)]
            for s in socks:
                s.sendto(frame, ("127.0.0.1", port))
                s.close()
            sent += len(socks)
            d.poll()  # keep the socket buffer from overflowing, so every datagram counts
            assert time.monotonic() - t0 < 60
        _settle(d, 0.1)
        assert sent == 20000 and d.counters["foreign_datagrams"] == sent
        assert d.telemetry.mode is FlightMode.OFFBOARD  # not one of them was believed
        assert not d.conn.clients and len(d.conn._queue) == 0  # no state per stranger
        real.heartbeat()
        d.send_velocity(0.5, 0.0, 0.0)
        after = _median_poll_ms(d)
        assert after < max(3 * before, 1.0), (before, after)
        time.sleep(0.02)
        assert any(m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" for m in real.received())
    finally:
        real.close(), d.close()


def test_a_flood_within_one_poll_is_bounded() -> None:
    d, port = _driver(vehicle=0)
    real = _Autopilot(port, 1)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        real.heartbeat()
        assert _poll_until(d, lambda: d.conn.peer is not None)
        for _ in range(3000):
            stranger.sendto(b"\xfd" + bytes(20), ("127.0.0.1", port))
        time.sleep(0.05)
        d.poll()
        assert 0 < d.counters["foreign_datagrams"] <= 2000  # one poll reads at most 2000
    finally:
        stranger.close(), real.close(), d.close()


# ---------------------------------------------------------------------------- signing
def _key_file(tmp_path: Path, key: bytes = KEY, mode: int = 0o600, name: str = "k") -> str:
    path = tmp_path / name
    path.write_text(key.hex() + "\n")
    path.chmod(mode)
    return str(path)


def test_a_key_file_is_32_bytes_of_hex_that_only_its_owner_reads(tmp_path: Path) -> None:
    assert read_key(_key_file(tmp_path)) == KEY
    bad = {
        "lets others read it": _key_file(tmp_path, mode=0o644, name="a"),
        "not hexadecimal": str(tmp_path / "b"),
        "31 bytes": _key_file(tmp_path, KEY[:31], name="c"),
        "all zero": _key_file(tmp_path, bytes(32), name="d"),
        "cannot be read": str(tmp_path / "missing"),
    }
    (tmp_path / "b").write_text("zz" * 32)
    (tmp_path / "b").chmod(0o600)
    for why, path in bad.items():
        with pytest.raises(ValueError, match=why):
            read_key(path)
    d = make_autopilot(AutopilotConfig(signing_key=bad["lets others read it"]), vehicle=0)
    with pytest.raises(ValueError, match="0600 expected"):
        d.open()


def test_mavsdk_cannot_sign_so_a_signing_key_is_refused() -> None:
    with pytest.raises(ValidationError, match="MAVSDK cannot sign"):
        AutopilotConfig(driver="mavsdk", signing_key="k")


def test_with_signing_only_signed_frames_count_and_everything_sent_is_signed(
    tmp_path: Path,
) -> None:
    (tmp_path / "vehicle0.key").write_text(KEY.hex())
    (tmp_path / "vehicle0.key").chmod(0o600)
    d, port = _driver(vehicle=0, signing_key=str(tmp_path / "vehicle{id}.key"))
    unsigned, wrong = _Autopilot(port, 1), _Autopilot(port, 1, key=bytes(32 * [7]))
    real = _Autopilot(port, 1, key=KEY)
    try:
        unsigned.heartbeat(PX4_HOLD)
        wrong.heartbeat(PX4_HOLD)
        _settle(d)
        assert d.counters["unsigned_refused"] == 1 and d.counters["bad_signature"] == 1
        assert d.conn.peer is None and d.telemetry.mode is FlightMode.UNKNOWN
        real.heartbeat()
        real.position(47.0, 8.0)
        assert _poll_until(d, lambda: d.telemetry.lat == 47.0)
        assert d.telemetry.mode is FlightMode.OFFBOARD
        d.send_velocity(1.0, 0.0, 0.0)
        time.sleep(0.05)
        got = real.received()
        assert got and all(m.get_signed() for m in got)
        assert real.signing.goodsig_count == len(got) and real.signing.badsig_count == 0
    finally:
        unsigned.close(), wrong.close(), real.close(), d.close()


def test_a_forged_frame_cannot_lock_the_genuine_sender_out(tmp_path: Path) -> None:
    """pymavlink records a stream's timestamp before checking the signature; we do not."""
    d, port = _driver(vehicle=0, signing_key=_key_file(tmp_path))
    forger, real = _Autopilot(port, 1, key=bytes(32 * [9])), _Autopilot(port, 1, key=KEY)
    try:
        forger.signing.link_id = real.signing.link_id
        forger.signing.timestamp = 2**48 - 10  # far ahead of the genuine stream
        forger.heartbeat(PX4_HOLD)
        _settle(d, 0.05)
        assert d.counters["bad_signature"] == 1
        real.heartbeat()
        assert _poll_until(d, lambda: d.telemetry.mode is FlightMode.OFFBOARD)
        replay = mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 1, PX4_HOLD, 4, 3)
        buf = replay.pack(real.mav)
        real.sock.sendto(buf, real.dest)
        real.sock.sendto(buf, real.dest)  # the same signed frame again: a replay
        _settle(d, 0.05)
        assert d.counters["bad_signature"] == 2 and d.telemetry.mode is FlightMode.HOLD
    finally:
        forger.close(), real.close(), d.close()


def test_the_pinned_link_is_a_pinned_udp_for_udp_urls_only() -> None:
    d = make_autopilot(AutopilotConfig(url="udpout:127.0.0.1:9"), vehicle=0)
    d.open()
    try:
        assert isinstance(d.conn, PinnedUdp) and d.conn.destination_addr == ("127.0.0.1", 9)  # type: ignore[attr-defined]
    finally:
        d.close()


def test_the_link_lives_while_the_autopilots_streams_flow_without_heartbeats() -> None:
    """A starved simulator's heartbeats came 3.4 s apart while its positions flowed: any
    message of the pinned autopilot keeps the link, silence loses it."""
    now = [0.0]
    d = MavlinkDriver(AutopilotConfig(url="udpin:127.0.0.1:0"), vehicle=0, clock=lambda: now[0])
    d.open()
    ap = _Autopilot(int(d.conn.port.getsockname()[1]), 1)
    try:
        ap.heartbeat()
        assert _poll_until(d, lambda: d.connected)
        for k in range(1, 9):  # 4 s of positions, no heartbeat: more than link_timeout (3 s)
            now[0] = 0.5 * k
            ap.position(47.0, 8.0 + k * 1e-6)
            assert _poll_until(d, lambda k=k: abs(d.telemetry.lon - 8.0 - k * 1e-6) < 2e-7)
            assert d.connected, now[0]
        now[0] += 3.0  # then nothing at all
        d.poll()
        assert not d.connected
    finally:
        ap.close(), d.close()


def test_between_ticks_receive_takes_in_telemetry_and_sends_nothing() -> None:
    d, port = _driver(vehicle=0)
    ap = _Autopilot(port, 1)
    try:
        ap.heartbeat()
        assert _poll_until(d, lambda: d.connected)
        _settle(d, 0.05)
        ap.received()  # what the polls sent (our heartbeat, stream requests)
        sent = d.counters["commands_sent"]
        ap.position(47.5, 8.5)
        deadline = time.monotonic() + 2.0
        while d.telemetry.lat != pytest.approx(47.5) and time.monotonic() < deadline:
            d.receive()
            time.sleep(0.005)
        assert d.telemetry.lat == pytest.approx(47.5)  # the position is taken in
        time.sleep(d.cfg.command_timeout + 0.05)  # a poll would resend what waits an ACK
        d.receive()
        assert d.counters["commands_sent"] == sent and ap.received() == []  # nothing sent
        d.poll()
        assert d.counters["commands_sent"] > sent  # the tick's poll does the resends
    finally:
        ap.close(), d.close()
    closed = MavlinkDriver(AutopilotConfig(url="udpin:127.0.0.1:0"), vehicle=0)
    closed.receive()  # a closed link is not opened between ticks
    assert closed.conn is None


def test_one_parser_used_again_per_datagram_says_what_a_fresh_one_says() -> None:
    from swarm_common.mavlink_signing import parse_datagram

    sender = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    sender.signing = new_signing(KEY, link_id=0)
    unsigned = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    pos = mav.MAVLink_global_position_int_message(5, 473977420, 85455940, 498000, 8000, 1, 2, 3, 0)
    beat = mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 1, PX4_OFFBOARD, 4, 3)
    signed = [m.pack(sender) for m in (pos, beat, pos)]
    plain = pos.pack(unsigned)
    datagrams = [
        signed[0], signed[0][:20], signed[1],  # a truncated frame, then a whole one
        b"\x00\x01garbage" + signed[2], plain, signed[0],  # a bad prefix; unsigned; a replay
        signed[1] + signed[2][:-3], beat.pack(sender) + pos.pack(sender), b"\xfd", b"",
    ]  # fmt: skip

    def described(msgs: list) -> list[tuple[str, bytes, str]]:
        return [(m.get_type(), bytes(m.get_msgbuf()), str(getattr(m, "reason", ""))) for m in msgs]

    fresh_state, reused_state = new_signing(KEY, 0), new_signing(KEY, 0)
    reused = datagram_parser(reused_state)
    for data in datagrams:
        want = described(datagram_parser(fresh_state).parse_buffer(data) or [])
        assert described(parse_datagram(reused, data)) == want, data
    assert fresh_state.stream_timestamps == reused_state.stream_timestamps
