"""Setting the autopilot's companion-loss parameters before arming, one at a time.

Pure bookkeeping, no I/O: the driver asks :meth:`FailsafeSetup.due` what to send (a
PARAM_SET) and hands every PARAM_VALUE to :meth:`FailsafeSetup.answer`. A parameter counts
as set once the autopilot reads back the value we asked for; until every one does, the
vehicle must not arm (:attr:`FailsafeSetup.why` says what is missing). The parameters are
set in the profile's order (ArduPilot's GCS failsafe is switched on last).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companion.autopilot.profiles.base import param_matches

RETRY_AFTER_REFUSAL = 5.0  # s between rounds once the autopilot refused every attempt


@dataclass
class FailsafeSetup:
    """The parameters ``wanted`` (name → value, in order), each sent up to
    ``retries`` + 1 times, ``timeout`` s apart, until it is read back."""

    wanted: dict[str, float]
    timeout: float
    retries: int
    confirmed: set[str] = field(default_factory=set)
    read_back: dict[str, float] = field(default_factory=dict)
    refused: str = ""  # why the last round failed ("" while none has)
    _sent_at: float = -math.inf
    _attempts: int = 0
    _resume_at: float = -math.inf

    @property
    def done(self) -> bool:
        return self.confirmed.issuperset(self.wanted)

    @property
    def current(self) -> str | None:
        """The first parameter not read back yet (None when all are)."""
        if self.confirmed.issuperset(self.wanted):
            return None  # the common case, every tick once set: no generator
        return next((n for n in self.wanted if n not in self.confirmed), None)

    @property
    def why(self) -> str:
        """Why the vehicle may not arm yet ("" when every parameter is set)."""
        name = self.current
        if name is None:
            return ""
        return self.refused or f"configuring failsafe: {name}"

    def due(self, now: float) -> str | None:
        """The parameter to send a PARAM_SET for now, or None (waiting, or all done)."""
        name = self.current
        if name is None or now < self._resume_at or now - self._sent_at < self.timeout:
            return None
        if self._attempts > self.retries:
            got = self.read_back.get(name)
            heard = "no PARAM_VALUE" if got is None else f"it reads back {got:g}"
            self.refused = (
                f"failsafe not configured: the autopilot did not take {name} = "
                f"{self.wanted[name]:g} ({heard}); retrying"
            )
            self._attempts = 0
            self._resume_at = now + RETRY_AFTER_REFUSAL
            self._sent_at = -math.inf
            return None
        self._attempts += 1
        self._sent_at = now
        return name

    def answer(self, name: str, value: float) -> bool:
        """A PARAM_VALUE for ``name``; True when it is one of ours, read back as wanted.

        A confirmed parameter changed later (by a ground station, say) is set again."""
        if name not in self.wanted:
            return False
        self.read_back[name] = value
        if param_matches(self.wanted[name], value):
            if name == self.current:
                self._attempts, self._sent_at, self.refused = 0, -math.inf, ""
            self.confirmed.add(name)
            return True
        self.confirmed.discard(name)
        return False
