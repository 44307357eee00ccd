"""The simulator's fast send path: the same bytes and the same schedule as the plain one."""

from __future__ import annotations

import math

import pytest

from sim_bridge import telemetry
from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.mavlink import mav
from sim_bridge.packing import pack_unsigned
from sim_bridge.personas import PX4, ArduPilot
from swarm_common.geodesy import GeoPoint


@pytest.mark.parametrize("persona", [PX4, ArduPilot])
@pytest.mark.parametrize("msg_id", sorted(telemetry.BUILDERS))
def test_every_telemetry_message_packs_to_pymavlinks_bytes(persona: type, msg_id: int) -> None:
    ap = Autopilot(3, persona(), GeoPoint(47.4, 8.5, 488.0), SimAutopilotSettings(), 0.0)
    enc = ap.encoder
    for seq, now in ((0, 0.0), (255, 12.34)):
        ap.advance(now, 0.02)
        ap.flight.now = now
        enc.seq = seq
        msg = telemetry.BUILDERS[msg_id](ap.flight, enc)
        assert pack_unsigned(msg, enc) == bytes(msg.pack(enc))


def test_text_arrays_and_trailing_zeros_pack_alike() -> None:
    enc = mav.MAVLink(None, srcSystem=250, srcComponent=191)
    enc.seq = 7
    msgs = [
        enc.statustext_encode(4, b"hello"),  # text: pymavlink's own path
        enc.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),  # all zero: one byte kept
        enc.command_ack_encode(400, 0, 0, 0, 0, 0),
        enc.heartbeat_encode(2, 12, 0, 0, 0, 3),
    ]
    for msg in msgs:
        assert pack_unsigned(msg, enc) == bytes(msg.pack(enc))
    assert len(pack_unsigned(msgs[1], enc)) == 10 + 1 + 2  # header, one payload byte, CRC


def test_streams_skip_gives_the_schedule_of_the_full_scan() -> None:
    rates = {telemetry.ATTITUDE: 15.0, telemetry.GLOBAL_POSITION_INT: 5.0, telemetry.VFR_HUD: 4.0}
    fast = telemetry.Streams(rates, max_hz=50.0, phase=0.3)
    full = telemetry.Streams(rates, max_hz=50.0, phase=0.3)
    skipped = 0
    for k in range(600):
        now = k * 0.02
        if k == 200:
            for s in (fast, full):
                s.set_rate(telemetry.HEARTBEAT, 2.0)
        if k == 350:
            for s in (fast, full):
                s.set_interval(telemetry.ATTITUDE, -1)
        skipped += now + 1e-9 < fast._earliest
        full._earliest = -math.inf  # never skip: the loop every time
        assert fast.due(now) == full.due(now), now
    assert fast.next_due == full.next_due
    assert skipped > 300  # the skip was taken (most steps send nothing on this link)
