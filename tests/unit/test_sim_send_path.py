"""The simulator's send path: the stream scan skipped until a stream is due gives the same
schedule as the full scan."""

from __future__ import annotations

import math

from sim_bridge import telemetry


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
