"""Acting on the autopilot: requests started at most once at a time, refusals logged.

The daemon decides; the actuator turns a decision into requests, never repeating one that
is waiting for its answer or was refused just now (a refused command is tried again after
``RETRY_AFTER`` seconds, and each refusal is counted and logged with its result).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable

from companion.autopilot.interface import Autopilot, CommandResult, Request
from companion.mission.states import State

log = logging.getLogger("companion")

RETRY_AFTER = 1.0  # s before a refused request is tried again

_ON_ENTRY = {State.HOLD: Request.HOLD, State.LAND: Request.LAND, State.RETURN: Request.RETURN}


class Actuator:
    """One vehicle's requests to its autopilot."""

    def __init__(
        self, autopilot: Autopilot, clock: Callable[[], float], counters: Counter[str], name: str
    ) -> None:
        self.autopilot = autopilot
        self.clock = clock
        self.counters = counters
        self.name = name
        self._sent_at: dict[Request, float] = {}

    def attempt(self, what: Request, value: float = math.nan) -> None:
        """Start ``what`` unless an attempt is under way or was refused just now."""
        ap = self.autopilot
        now = self.clock()
        if ap.pending(what) or now - self._sent_at.get(what, -math.inf) < RETRY_AFTER:
            return
        result = ap.result(what)
        if result not in (None, CommandResult.ACCEPTED):
            assert result is not None
            log.warning("%s: %s refused (%s), retrying", self.name, what.value, result.value)
            self.counters[f"refused_{what.value}_{result.value}"] += 1
        self._sent_at[what] = now
        ap.request(what, value)

    def enter(self, state: State) -> None:
        """What entering ``state`` asks of the autopilot (now, in the tick that decided it).

        A new state is a new decision: no request is held back by an earlier attempt's
        retry delay."""
        self._sent_at.clear()
        if state is State.CONNECT:
            self.autopilot.open()  # reconnect
            return
        request = _ON_ENTRY.get(state)
        if request is not None:
            self.attempt(request)
