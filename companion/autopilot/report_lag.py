"""How late the autopilot's reports arrive, from their own boot-time stamps.

The autopilot's clock and ours need not agree, only run at the same rate. The offset
``arrival − stamp`` is the link's latency plus a constant; its smallest value seen is the
latency floor, and the excess over it is how much later than usual this report arrived.
A link that queues (a starved process, a saturated radio) or an autopilot whose clock runs
slow (a starved simulator) shows as a growing excess, which makes the report stale however
recently it arrived. The floor may rise by :data:`FLOOR_RISE` s per s, far more than two
crystals drift apart (about 1e-4): a clock 10 % slow, or a queue growing slower than that,
is forgotten as it goes, and a step in latency fades at that rate (a simulator that once
gave up a second it could not catch up is on time again within 10 s).
Stamps that do not advance (an autopilot that leaves them 0) give no estimate: lag 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

FLOOR_RISE = 0.1  # s per s the latency floor may rise by itself
REBOOT_STEP_S = 1.0  # a stamp this far behind the last one: the autopilot rebooted


@dataclass
class ReportLag:
    """Feed every stamped report to :meth:`update`; ``lag`` is the newest report's excess."""

    lag: float = 0.0
    rebooted: bool = False  # the last update's stamp stepped back: a new boot, a new clock
    _floor: float = math.inf
    _last_arrival: float = math.nan
    _last_stamp: float = math.nan

    def update(self, arrival: float, stamp: float) -> float:
        """The excess latency of a report stamped ``stamp`` (autopilot s) that arrived at
        ``arrival`` (our monotonic s); non-finite input leaves the estimate as it was."""
        self.rebooted = False
        if not (math.isfinite(arrival) and math.isfinite(stamp)):
            return self.lag
        if stamp < self._last_stamp - REBOOT_STEP_S:
            self._floor = math.inf  # a new boot: a new clock
            self.rebooted = True
        elif stamp <= self._last_stamp:
            return self.lag  # a repeated (or unfilled, always 0) stamp tells nothing new
        offset = arrival - stamp
        if math.isfinite(self._floor):
            self._floor += FLOOR_RISE * max(arrival - self._last_arrival, 0.0)
        self._floor = min(self._floor, offset)
        self._last_arrival, self._last_stamp = arrival, stamp
        self.lag = offset - self._floor
        return self.lag
