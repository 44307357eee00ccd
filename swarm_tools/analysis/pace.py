"""How fast the autopilots' clocks ran against the wall clock in a recorded flight.

Every companion's tlog stamps each frame with the wall time it arrived; the autopilot's
own GLOBAL_POSITION_INT carries its boot time. Their ratio over the flight is 1 for a real
autopilot. A simulator starved of CPU runs slow (its vehicles fly in slow motion while the
companions keep real time), and a flight flown so says nothing about real ones.
"""

from __future__ import annotations

import math
from pathlib import Path

from pymavlink import mavutil


def autopilot_pace(tlog: Path) -> float:
    """Autopilot seconds per wall second from the first to the last position report of
    ``tlog`` (NaN with fewer than two, or across a reboot)."""
    conn = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    first: tuple[float, float] | None = None
    last: tuple[float, float] | None = None
    try:
        while (msg := conn.recv_match(type="GLOBAL_POSITION_INT")) is not None:
            sample = (float(msg._timestamp), msg.time_boot_ms / 1000.0)
            if last is not None and sample[1] < last[1]:
                return math.nan  # the autopilot rebooted: two clocks
            first = first or sample
            last = sample
    finally:
        conn.close()
    if first is None or last is None or last[0] <= first[0]:
        return math.nan
    return (last[1] - first[1]) / (last[0] - first[0])


def slowest_pace(folder: Path) -> float:
    """The slowest :func:`autopilot_pace` of the ``*.tlog`` files in ``folder`` (NaN: none)."""
    paces = [p for f in sorted(folder.glob("*.tlog")) if math.isfinite(p := autopilot_pace(f))]
    return min(paces) if paces else math.nan
