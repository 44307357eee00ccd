"""The autopilot's own words: each STATUSTEXT logged, the latest pre-arm reason kept.

Both drivers feed it (pymavlink: the STATUSTEXT message; MAVSDK: its status-text
subscription), so a refusal such as ArduPilot's "PreArm: Need Position Estimate" reaches
the companion's log and the not-ready reason, whichever driver flies.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

log = logging.getLogger("companion")

# How each autopilot starts a pre-arm failure (ArduPilot check_failed(); PX4's health
# checks and Commander's arming refusal).
PREARM_PREFIXES = ("PreArm:", "Arm:", "Preflight Fail", "Arming denied")
REPEAT_QUIET_S = 10.0  # the same text again within this many seconds is counted, not logged


def log_level(severity: int) -> int:
    """The logging level of a MAV_SEVERITY (0 emergency … 7 debug)."""
    if severity <= 4:  # emergency, alert, critical, error, warning
        return logging.WARNING
    return logging.INFO if severity <= 6 else logging.DEBUG


@dataclass
class AutopilotTexts:
    """What the autopilot said, for the log and for :meth:`explain`."""

    name: str = "autopilot"  # who says it, in the log lines
    last_prearm: str = ""  # its latest pre-arm failure, until it is ready
    heard_count: int = 0
    repeats: int = 0  # texts heard again within REPEAT_QUIET_S, not logged again
    _logged_at: dict[str, float] = field(default_factory=dict)
    _chunks: dict[int, list[str]] = field(default_factory=dict)  # long texts, by their id

    def heard(self, text: str, severity: int, now: float, text_id: int = 0, seq: int = 0) -> None:
        """One STATUSTEXT at monotonic time ``now``: logged at its severity's level. A long
        text comes in chunks of one ``text_id`` (0: not chunked), ``seq`` 0, 1, …; it is
        whole at the first chunk shorter than 50 bytes."""
        text = text.replace("\x00", "")
        if text_id:
            parts = self._chunks.setdefault(text_id, [])
            if seq != len(parts):  # a chunk lost or out of order: start afresh
                parts.clear()
                if seq != 0:
                    return
            parts.append(text)
            if len(text.encode()) >= 50 and len(parts) < 4:
                return  # more to come
            text = "".join(self._chunks.pop(text_id))
            if len(self._chunks) > 20:  # never finished: bounded, whatever arrives
                self._chunks.clear()
        text = text.strip()
        if not text:
            return
        self.heard_count += 1
        if text.startswith(PREARM_PREFIXES):
            self.last_prearm = text
        if now - self._logged_at.get(text, -REPEAT_QUIET_S) < REPEAT_QUIET_S:
            self.repeats += 1
            return
        if len(self._logged_at) > 100:  # bounded, whatever the autopilot says
            self._logged_at.clear()
        self._logged_at[text] = now
        log.log(log_level(severity), "%s says: %s", self.name, text)

    def explain(self, ready: bool, why: str) -> str:
        """The not-ready reason with the autopilot's latest pre-arm words added; once it
        is ready, those words are forgotten."""
        if ready:
            self.last_prearm = ""
            return why
        return f"{why}; it says: {self.last_prearm}" if self.last_prearm else why


def mav_severity_of_mavsdk(kind: int) -> int:
    """MAVSDK's StatusTextType (0 debug … 7 emergency) as a MAV_SEVERITY."""
    return 7 - max(0, min(7, kind))
