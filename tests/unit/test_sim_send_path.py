"""The simulator's send path: the stream scan skipped until a stream is due gives the same
schedule as the full scan."""

from __future__ import annotations

import math
import random

import pytest

from sim_bridge import telemetry
from sim_bridge.personas import PERSONAS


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


def _due_before(s: telemetry.Streams, now: float) -> list[int]:
    """Session 8's ``Streams.due`` (full scan), the reference for the rewritten one."""
    out = []
    for msg_id, interval in s.interval.items():
        t = s.next_due.get(msg_id)
        if t is None and s.phase > 0.0:
            s.next_due[msg_id] = t = now + s.phase * interval
        if t is None or now + 1e-9 >= t:
            out.append(msg_id)
            base = now if t is None or now - t > interval else t
            s.next_due[msg_id] = base + interval
    return out


@pytest.mark.parametrize("phase", [0.0, 0.3, 0.75])
def test_streams_due_schedules_as_the_full_scan_before(phase: float) -> None:
    rng = random.Random(int(phase * 100))
    ids = sorted(telemetry.BUILDERS)[:9]
    new = telemetry.Streams(PERSONAS["px4"]().api_stream_hz, max_hz=50.0, phase=phase)
    ref = telemetry.Streams(PERSONAS["px4"]().api_stream_hz, max_hz=50.0, phase=phase)
    sent = 0
    for k in range(3000):
        now = k * 0.02 + (0.5 if k > 1500 else 0.0)  # a jump: sends missed are not queued
        if rng.random() < 0.01:
            msg_id, hz = rng.choice(ids), rng.choice([0.0, 0.7, 4.0, 50.0, 200.0])
            for s in (new, ref):
                s.set_rate(msg_id, hz)
        if rng.random() < 0.005:
            msg_id, us = rng.choice(ids), rng.choice([-1.0, 0.0, 1e5, 3e4])
            for s in (new, ref):
                s.set_interval(msg_id, us)
        got = new.due(now)
        assert got == _due_before(ref, now), (k, now)
        sent += len(got)
    assert new.next_due == ref.next_due and sent > 3000
