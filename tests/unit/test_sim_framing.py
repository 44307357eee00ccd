"""sim_bridge.framing: the simulator's unsigned frames are pymavlink's, byte for byte."""

from __future__ import annotations

import random

import pytest

from sim_bridge import framing, telemetry
from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.mavlink import ProtocolVersion, mav
from sim_bridge.personas import PERSONAS
from swarm_common.geodesy import GeoPoint


def _autopilot(persona: str) -> Autopilot:
    home = GeoPoint(47.39, 8.54, 488.0)
    return Autopilot(7, PERSONAS[persona](), home, SimAutopilotSettings(), 0.0)


def _pymavlink(msg: object, seq: int, sysid: int, compid: int) -> bytes:
    enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    enc.seq = seq
    return bytes(msg.pack(enc))  # type: ignore[attr-defined]


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_every_telemetry_message_framed_as_pymavlink_frames_it(persona: str) -> None:
    ap = _autopilot(persona)
    rng = random.Random(3)
    for k in range(40):  # boot, GPS, ready: the fields move through their cases
        now = 0.5 * k
        ap.advance(now, 0.02)
        ap.flight.now = now
        for msg_id, build in telemetry.BUILDERS.items():
            msg = build(ap.flight, ap.encoder)
            seq, sysid, compid = rng.randrange(256), rng.randrange(1, 256), rng.randrange(256)
            assert framing.frame(msg, seq, sysid, compid) == _pymavlink(msg, seq, sysid, compid), (
                msg_id
            )


def test_trailing_zeros_arrays_strings_and_the_extensions() -> None:
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [
        enc.heartbeat_encode(0, 0, 0, 0, 0, 0),  # all zero: one payload byte stays
        enc.statustext_encode(mav.MAV_SEVERITY_INFO, b"PreArm: Need Position Estimate", 3, 1),
        enc.statustext_encode(mav.MAV_SEVERITY_INFO, b"x" * 50),
        enc.param_value_encode(b"COM_OF_LOSS_T", 1.0, mav.MAV_PARAM_TYPE_REAL32, 400, 12),
        enc.command_ack_encode(400, 0, 0, 0, 255, 190),
        enc.command_ack_encode(400, 4, 100, 7, 255, 190),
        enc.battery_status_encode(0, 0, 0, 2500, [4000] * 4 + [65535] * 6, 50, -1, -1, 90),
        enc.file_transfer_protocol_encode(0, 255, 190, list(range(251))),
        ProtocolVersion(200, 100, 200, b"", b""),
    ]
    for msg in msgs:
        for seq in (0, 1, 255):
            assert framing.frame(msg, seq, 244, 1) == _pymavlink(msg, seq, 244, 1)


def test_a_frame_parses_back_and_leaves_the_message_as_it_was() -> None:
    enc = mav.MAVLink(None, srcSystem=9, srcComponent=1)
    msg = enc.attitude_encode(1234, 0.1, -0.2, 3.0, 0.01, 0.02, -0.03)
    before = dict(vars(msg))
    buf = framing.frame(msg, 17, 9, 1)
    assert dict(vars(msg)) == before  # nothing left on it (the tap reads pymavlink's state)
    got = mav.MAVLink(None).parse_char(buf)
    assert got.get_type() == "ATTITUDE" and got.get_seq() == 17 and got.get_srcSystem() == 9
    assert got.time_boot_ms == 1234 and got.yaw == pytest.approx(3.0)


def test_the_pure_python_crc_agrees_with_fastcrc(monkeypatch: pytest.MonkeyPatch) -> None:
    enc = mav.MAVLink(None, srcSystem=3, srcComponent=1)
    msg = enc.global_position_int_encode(10, 473977420, 85455940, 488000, 0, 1, -2, 3, 9000)
    fast = framing.frame(msg, 5, 3, 1)
    monkeypatch.setattr(framing, "_fast_crc", None)
    assert framing.frame(msg, 5, 3, 1) == fast
