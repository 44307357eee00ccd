"""When a safety hold ends by itself, pure (the daemon passes the time in).

A hold the safety filter asked for ("safety: data not trustworthy") is resumed once its
cause has been gone for ``after`` s without a break: own telemetry fresh and a fresh ring
member whenever others are present. Only while the autopilot still holds the vehicle for
us: a pilot, a failsafe (a land, a return) or the operator that took it keeps it, and an
operator's hold waits for the operator's ``start``.
"""

from __future__ import annotations


class SafetyResume:
    """How long a safety hold's cause has been gone."""

    def __init__(self, after: float | None) -> None:
        self.after = after  # s (None: never resume by itself)
        self._clear_since: float | None = None

    def due(self, safety_held: bool, autopilot_holding: bool, trusted: bool, now: float) -> bool:
        """True once the data have been trustworthy for ``after`` s of this safety hold."""
        if self.after is None or not (safety_held and autopilot_holding and trusted):
            self._clear_since = None
            return False
        if self._clear_since is None:
            self._clear_since = now
        return now - self._clear_since >= self.after
