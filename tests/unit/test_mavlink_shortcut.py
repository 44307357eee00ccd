"""The autopilot link's shortcut (a datagram taken in without pymavlink's decode) does what
pymavlink's parser and the driver's ``_on_message`` do, datagram by datagram: on the
simulator's own frames, plain and signed, and on malformed, truncated, unsigned, badly
signed and replayed ones; and what it takes in is still refused and counted when it must be.

Each datagram goes over loopback UDP to two drivers, one with the shortcut and one without,
and each driver takes it in (``receive``) before the next is sent.
"""

from __future__ import annotations

import asyncio
import os
import random
import socket
import struct
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav

import sim_bridge.fleet as fleet_mod
from companion.autopilot.mavlink_driver import MavlinkDriver
from companion.autopilot.yaw import yaw_for
from companion.config import AutopilotConfig
from swarm_common.mavlink_signing import new_signing, now_timestamp
from swarm_tools.bench import fuzz_frames
from swarm_tools.bench.sim_frames_digest import frames

KEY = bytes(range(1, 33))
GPI = mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


@pytest.fixture(scope="module")
def sim_datagrams() -> list[bytes]:
    """A scripted flight's datagrams (no socket bound): vehicle 0's (system 1, PX4) on both
    its links, and vehicle 1's (system 2, a stranger to a driver of vehicle 0)."""
    bound = fleet_mod.bound_socket
    try:
        out = asyncio.run(frames(700, False))
    finally:
        fleet_mod.bound_socket = bound  # frames() swaps it for one that binds nothing
    return [buf for (vehicle, _), _, buf in out if vehicle in (0, 1)]


def _messages(datagram: bytes) -> list[Any]:
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    return [m for m in parser.parse_buffer(datagram) or [] if m.get_type() != "BAD_DATA"]


def _signed(datagrams: list[bytes], key: bytes) -> list[bytes]:
    """The same messages, each from its own (system, component) encoder signing with ``key``."""
    encoders: dict[tuple[int, int], Any] = {}
    out = []
    for datagram in datagrams:
        for msg in _messages(datagram):
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if src not in encoders:
                encoders[src] = mav.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
                encoders[src].signing = new_signing(key, link_id=0)
            out.append(bytes(msg.pack(encoders[src])))
    return out


def _broken(rng: random.Random, good: list[bytes], key: bytes | None) -> Iterator[bytes]:
    """Malformed and hostile variants of ``good`` frames, mixed in among good ones."""
    for k, frame in enumerate(good):
        yield frame
        if k % 7:
            continue
        n = len(frame)
        yield frame[: rng.randrange(1, n)]  # cut short
        yield frame + frame  # two frames in one datagram
        yield frame + b"\x00"  # a byte too many
        yield frame[:-1] + bytes([frame[-1] ^ 0x5A])  # the CRC (or signature) off
        yield bytes([frame[0], (frame[1] + 1) & 0xFF]) + frame[2:]  # the length byte off
        yield bytes([frame[0], frame[1], frame[2] | 0x02]) + frame[3:]  # unknown incompat flag
        flipped = bytearray(frame)
        flipped[rng.randrange(10, n - 2)] ^= 1 << rng.randrange(8)
        yield fuzz_frames.recrc(bytes(flipped))  # mutated, CRC made right (if unsigned)
        yield frame  # a replay
        yield fuzz_frames.frame(rng, fuzz_frames.KINDS[k % len(fuzz_frames.KINDS)], 1, key)
    for msg in _messages(good[0]) + _messages(good[-1]):
        yield bytes(msg.pack(mav.MAVLink(None, 1, 1), force_mavlink1=True))
    yield b""


class _Pair:
    """A driver with the shortcut and one without, fed the same datagrams."""

    def __init__(self, key_file: str | None) -> None:
        self.now = 100.0
        self.drivers = []
        for fast in (True, False):
            cfg = AutopilotConfig(url="udpin:127.0.0.1:0", signing_key=key_file)
            d = MavlinkDriver(cfg, clock=lambda: self.now, vehicle=0, fast_path=fast)
            d.open()
            self.drivers.append(d)
        self.fast, self.slow = self.drivers
        self.slow.conn.mav.signing.timestamp = self.fast.conn.mav.signing.timestamp
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.taken = 0
        shortcut = self.fast._shortcut

        def counted(data: bytes, now: float) -> bool:
            took = shortcut(data, now)
            self.taken += took
            return took

        self.fast._shortcut = counted  # type: ignore[method-assign]

    def feed(self, datagram: bytes) -> None:
        self.now += 0.02
        for d in self.drivers:
            self.sock.sendto(datagram, d.conn.port.getsockname())
            d.receive()

    def close(self) -> None:
        self.sock.close()
        for d in self.drivers:
            d.close()


@contextmanager
def _pair(key_file: str | None = None) -> Iterator[_Pair]:
    pair = _Pair(key_file)
    try:
        yield pair
    finally:
        pair.close()


def _state(d: MavlinkDriver) -> str:
    """All the driver keeps of what it heard (repr: NaN equals NaN)."""
    s = d.conn.mav.signing
    return repr((
        asdict(d.telemetry), sorted(d.counters.items()), d.home_alt, d.target, d.conn.peer,
        d._kind, d._sensors_health, d._sys_status_seen, d._gps_fix, vars(d.report_lag),
        sorted(s.stream_timestamps.items()), s.timestamp, s.sig_count, s.goodsig_count,
        s.badsig_count, d._pending, d._results,
    ))  # fmt: skip


def _key_file(tmp_path: Path) -> str:
    path = tmp_path / "vehicle0.key"
    path.write_text(KEY.hex())
    path.chmod(0o600)
    return str(path)


def _same_on_every_datagram(pair: _Pair, datagrams: list[bytes]) -> None:
    for k, datagram in enumerate(datagrams):
        pair.feed(datagram)
        assert _state(pair.fast) == _state(pair.slow), f"datagram {k}: {datagram.hex()}"


def test_the_shortcut_does_what_the_parser_does_on_the_simulators_frames(
    sim_datagrams: list[bytes],
) -> None:
    corpus = list(_broken(random.Random(1), sim_datagrams, None))
    with _pair() as pair:
        _same_on_every_datagram(pair, corpus)
        assert pair.taken > len(sim_datagrams) / 2  # the shortcut took most of them
        t, c = pair.fast.telemetry, pair.fast.counters
        assert t.received > 0 and t.gps_fix == 3 and c["bad_data"] > 100


def test_the_shortcut_does_what_the_parser_does_on_signed_frames(
    sim_datagrams: list[bytes], tmp_path: Path
) -> None:
    good = _signed(sim_datagrams, KEY)
    corpus = [*_broken(random.Random(2), good, KEY), *_signed(sim_datagrams[:50], bytes(32 * [7]))]
    corpus += list(_broken(random.Random(3), sim_datagrams[:300], None))  # unsigned
    with _pair(_key_file(tmp_path)) as pair:
        _same_on_every_datagram(pair, corpus)
        assert pair.taken > len(sim_datagrams) / 2
        c = pair.fast.counters
        assert c["bad_signature"] > 100 and c["unsigned_refused"] > 100
        assert pair.fast.telemetry.received > 0


def _position(enc: Any, lat: float, stamp_ms: int = 1000) -> bytes:
    msg = mav.MAVLink_global_position_int_message(
        stamp_ms, int(lat * 1e7), 85000000, 498000, 10000, 0, 0, 0, 0
    )
    return bytes(msg.pack(enc))


def _pinned(pair: _Pair, enc: Any) -> None:
    hb = mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 1, 6 << 16, 4, 3)
    pair.feed(bytes(hb.pack(enc)))
    assert pair.fast.conn.peer is not None


@pytest.mark.parametrize("how", ["bad CRC", "cut", "unsigned", "wrong key", "replay"])
def test_a_position_refused_by_the_parser_is_refused_and_counted_with_the_shortcut(
    how: str, tmp_path: Path
) -> None:
    signed = how != "bad CRC" and how != "cut"
    with _pair(_key_file(tmp_path) if signed else None) as pair:
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        if signed:
            enc.signing = new_signing(KEY, link_id=0)
        _pinned(pair, enc)
        first = _position(enc, 47.0)
        pair.feed(first)
        d = pair.fast
        assert d.telemetry.lat == 47.0 and pair.taken == 1
        other: Callable[[], bytes] = {
            "bad CRC": lambda: (lambda f: f[:-1] + bytes([f[-1] ^ 1]))(_position(enc, 48.0, 1020)),
            "cut": lambda: _position(enc, 48.0, 1020)[:-3],
            "unsigned": lambda: _position(mav.MAVLink(None, 1, 1), 48.0, 1020),
            "wrong key": lambda: _wrongly_signed(48.0),
            "replay": lambda: first,
        }[how]
        pair.feed(other())
        assert d.telemetry.lat == 47.0 and pair.taken == 1  # left to the parser, refused
        counter = {"bad CRC": "bad_data", "cut": None, "unsigned": "unsigned_refused"}
        counted = counter.get(how, "bad_signature")  # a cut frame is dropped uncounted
        assert sum(d.counters.values()) == 1 + (counted is not None)  # peer_pinned, that
        if counted is not None:
            assert d.counters[counted] == 1
        assert _state(pair.fast) == _state(pair.slow)


def _wrongly_signed(lat: float) -> bytes:
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    enc.signing = new_signing(bytes(32 * [7]), link_id=0)
    enc.signing.timestamp = now_timestamp() + 10**9  # far ahead: must not lock the stream
    return _position(enc, lat, 1020)


def test_the_shortcut_reads_only_the_pinned_autopilots_frames() -> None:
    with _pair() as pair:
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        pair.feed(_position(enc, 10.0))  # before the heartbeat pinned its address
        assert pair.fast.counters["before_pin"] == 1 and pair.taken == 0
        _pinned(pair, enc)
        pair.feed(_position(mav.MAVLink(None, srcSystem=1, srcComponent=2), 11.0))
        pair.feed(_position(mav.MAVLink(None, srcSystem=7, srcComponent=1), 12.0))
        assert pair.taken == 0 and pair.fast.telemetry.received == -float("inf")
        pair.feed(_position(enc, 47.0))
        assert pair.taken == 1 and pair.fast.telemetry.lat == 47.0
        assert _state(pair.fast) == _state(pair.slow)


def test_a_frame_of_a_message_the_driver_does_not_read_is_checked_and_not_decoded() -> None:
    with _pair() as pair:
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        _pinned(pair, enc)
        hud = bytes(mav.MAVLink_vfr_hud_message(1.0, 1.0, 90, 50, 10.0, 0.1).pack(enc))
        pair.feed(hud)
        assert pair.taken == 1 and pair.fast.telemetry.heard_at == pair.now
        pair.feed(hud[:-2] + struct.pack("<H", 0))  # a bad CRC
        assert pair.taken == 1 and pair.fast.counters["bad_data"] == 1
        assert _state(pair.fast) == _state(pair.slow)


class _Wire:
    """Stands in for the link's file: keeps each frame written."""

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


@pytest.mark.parametrize("yaw", ["hold", "velocity"])
@pytest.mark.parametrize("signed", [False, True])
def test_the_kept_setpoint_and_heartbeat_send_what_pymavlinks_send_calls_do(
    yaw: str, signed: bool, tmp_path: Path
) -> None:
    key = _key_file(tmp_path) if signed else None
    cfg = AutopilotConfig(url="udpin:127.0.0.1:0", signing_key=key, yaw=yaw)  # type: ignore[arg-type]
    clock = [10.0]
    d = MavlinkDriver(cfg, clock=lambda: clock[0], vehicle=2)
    d.open()
    try:
        got, want = _Wire(), _Wire()
        d.conn.write = got.write  # type: ignore[method-assign]
        twin = mav.MAVLink(want, srcSystem=d.conn.mav.srcSystem, srcComponent=191)
        twin.signing = d.conn.mav.signing if signed else twin.signing
        rng = random.Random(4)
        for k in range(40):
            vn, ve, vd = (rng.uniform(-3, 3) * (k % 3 != 0) for _ in range(3))
            twin.seq, stamp = d.conn.mav.seq, twin.signing.timestamp
            d.send_velocity(vn, ve, vd)
            twin.signing.timestamp = stamp  # the same signing state for the twin's frame
            heading = yaw_for(yaw, vn, ve)
            mask = 0x0DC7 if heading is None else 0x09C7
            twin.set_position_target_local_ned_send(
                0, 3, 1, mav.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0,
                heading or 0.0, 0,
            )  # fmt: skip
        if not signed:  # the heartbeat, due at the first poll (signed: stamps follow the clock)
            twin.seq = d.conn.mav.seq
            d.poll()
            twin.heartbeat_send(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                mav.MAV_STATE_ACTIVE,
            )  # fmt: skip
            got.frames = got.frames[:41]  # the poll's stream requests follow (none: no link)
        assert got.frames == want.frames and len(got.frames) == 40 + (not signed)
    finally:
        d.close()


def test_peek_checks_the_crc_with_a_pymavlink_that_has_no_fastcrc(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """pyproject allows pymavlink 2.4.40, whose dialect has no ``mcrf4xx`` (fastcrc came to
    it later): the module still imports, and peek checks the CRC by pymavlink's x25crc."""
    import importlib

    from companion.autopilot import frame_peek
    from swarm_common.mavlink_signing import datagram_parser

    monkeypatch.delattr(mav, "mcrf4xx")
    monkeypatch.setattr(mav, "x25crc", getattr(mav, "_x25crc_slow", mav.x25crc))
    try:
        older = importlib.reload(frame_peek)
        parser = datagram_parser(new_signing(None, 0))
        good = _position(mav.MAVLink(None, srcSystem=1, srcComponent=1), 47.0)
        assert older.peek(parser, good) == (GPI, 1, 1, False, len(good) - 2)
        assert older.peek(parser, good[:-1] + bytes([good[-1] ^ 1])) is None
    finally:
        monkeypatch.undo()
        importlib.reload(frame_peek)
    assert frame_peek._MCRF4XX is not None  # as it was
