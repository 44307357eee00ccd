"""When a safety hold ends by itself, pure (the daemon passes the time in).

A hold the safety filter asked for ("safety: data not trustworthy") is resumed once its
cause has been gone for ``after`` s without a break: own telemetry fresh and a fresh ring
member whenever others are present. Only while the autopilot still holds the vehicle for
us: a pilot, a failsafe (a land, a return) or the operator that took it keeps it, and an
operator's hold waits for the operator's ``start``.

Our own stall (SIGSTOP, a swapped-out or starved host) is a break: two calls more than
``stall_after`` s apart start the spell again, so the spell is of ticks that saw the data
(as :mod:`companion.bus.link_watch` measures silence over awake time). Without it, trust
seen in the tick before a freeze and in the first tick after made a frozen companion
resume on one look at data that arrived, unjudged, while it slept.
"""

from __future__ import annotations

STALL_AFTER = 1.0  # s between two calls beyond which the gap is our stall, not a spell


class SafetyResume:
    """How long a safety hold's cause has been gone."""

    def __init__(self, after: float | None, stall_after: float = STALL_AFTER) -> None:
        self.after = after  # s (None: never resume by itself)
        self.stall_after = stall_after
        self._clear_since: float | None = None
        self._last: float | None = None  # the last call's time

    def due(self, safety_held: bool, autopilot_holding: bool, trusted: bool, now: float) -> bool:
        """True once the data have been trustworthy for ``after`` s of this safety hold,
        looked at every tick (a gap of more than ``stall_after`` starts the spell again)."""
        stalled = self._last is not None and now - self._last > self.stall_after
        self._last = now
        if stalled:
            self._clear_since = None
        if self.after is None or not (safety_held and autopilot_holding and trusted):
            self._clear_since = None
            return False
        if self._clear_since is None:
            self._clear_since = now
        return now - self._clear_since >= self.after
