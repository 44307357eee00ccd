"""A companion restarted with its wall clock behind the last signing timestamp its autopilot
accepted from it. The autopilot refuses every frame of a known stream (link id, system,
component) not newer than the last; but a receiver moves its link's timestamp up to every
newer stamp it accepts, and signs with that (the MAVLink C library in PX4 and ArduPilot,
pymavlink, our check and our simulator alike). So the restarted companion's stamps jump past
the autopilot's at its first accepted frame, and the driver reads before it first sends:
no frame of it is refused (seen on real processes too, docs/reliability.md)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.autopilot import mavlink_driver
from companion.autopilot.mavlink_driver import SIGNING_LINK_ID, MavlinkDriver
from companion.config import AutopilotConfig
from sim_bridge.signing import VehicleSigning
from swarm_common.mavlink_signing import datagram_parser, new_signing, now_timestamp
from tests.unit.test_mavlink_trust import KEY, _Autopilot, _poll_until

BEHIND = 300 * 100_000  # 5 min in 10 µs units


def _heartbeat() -> mav.MAVLink_message:
    return mav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)


def _frame(signing: object, sysid: int, compid: int) -> bytes:
    sender = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    sender.signing = signing
    return bytes(_heartbeat().pack(sender))


def _takes(signing: object, frame: bytes) -> bool:
    msgs = datagram_parser(signing).parse_buffer(bytearray(frame)) or []
    return any(m.get_type() == "HEARTBEAT" and m.get_signed() for m in msgs)


def test_the_simulator_refuses_a_stamp_behind_and_its_own_frames_lift_the_sender() -> None:
    sim = VehicleSigning(KEY)
    api = sim.link("api")
    before = new_signing(KEY, SIGNING_LINK_ID)  # the companion before its restart
    assert _takes(api, _frame(before, 1, 191))
    after = new_signing(KEY, SIGNING_LINK_ID)  # restarted, its clock 5 min behind
    after.timestamp = now_timestamp() - BEHIND
    assert not _takes(api, _frame(after, 1, 191))  # a replay, to the simulator
    encoder = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    assert _takes(after, sim.pack(_heartbeat(), encoder, "api"))  # it hears the autopilot
    assert _takes(api, _frame(after, 1, 191))  # and is heard again


def test_a_driver_restarted_with_its_clock_behind_is_heard_from_its_first_frame(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    key = tmp_path / "vehicle0.key"
    key.write_text(KEY.hex())
    key.chmod(0o600)
    ap = _Autopilot(0, 1, key=KEY)  # one autopilot all along: it keeps our stream's stamp
    try:
        for behind_s in (0.0, 300.0):
            monkeypatch.setattr(mavlink_driver, "wall_clock", lambda b=behind_s: time.time() - b)
            d = MavlinkDriver(
                AutopilotConfig(url="udpin:127.0.0.1:0", signing_key=str(key)), vehicle=0
            )
            d.open()
            try:
                ap.dest = ("127.0.0.1", int(d.conn.port.getsockname()[1]))
                ap.heartbeat()
                assert _poll_until(d, lambda d=d: d.conn.peer is not None)
                for _ in range(5):
                    d.send_velocity(1.0, 0.0, 0.0)
                time.sleep(0.05)
                got = ap.received()
                assert ap.signing.badsig_count == 0
                assert sum(m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" for m in got) == 5
            finally:
                d.close()
    finally:
        ap.close()
