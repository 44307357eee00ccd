"""The climb's horizontal command: hold the point where the climb began.

A real autopilot drifts sideways while it takes off (PX4 SIH ended take-offs 2.1–2.6 m from
where they began) and tracks a velocity with an error of its own; neither shows in the
commanded velocity. A proportional hold leaves ``d / CLIMB_HOLD_GAIN`` m behind a drift of
``d`` m/s: the persona's take-off drift peaks near 0.8 m/s, so 1.5 /s left 0.5 m per
vehicle, and with the tracking error two vehicles that started 4 m apart came below 3 m.
The gain stays well inside the loop's stability with 0.25 s of telemetry and command delay
(an integral term did not: it oscillated at that delay).

While climbing, the safety filter also keeps ``safety.climb_margin`` beyond the safety
distance, so that the guard turns a vehicle away before the unseen drift brings it to it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

CLIMB_HOLD_GAIN = 2.5  # 1/s: speed back toward the climb's start, per metre away from it
CLIMB_HOLD_MAX = 1.5  # m/s per axis at most


def climb_hold(start: NDArray[np.float64], pos: NDArray[np.float64]) -> NDArray[np.float64]:
    """Horizontal velocity (north, east m/s) back toward ``start`` from ``pos`` (both N, E)."""
    err = np.asarray(start, dtype=float)[:2] - np.asarray(pos, dtype=float)[:2]
    return np.clip(CLIMB_HOLD_GAIN * err, -CLIMB_HOLD_MAX, CLIMB_HOLD_MAX)
