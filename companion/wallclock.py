"""The companion's wall clock: ``time.time()`` plus an injected offset (for tests only).

``SWARM_WALL_CLOCK_OFFSET`` (seconds, may be negative) shifts this process's wall clock, so
a test bed can run one companion with a clock that is off, as an unsynchronised host would
be. Unset, empty or unreadable: no offset (a bad value never stops the daemon). The control
law and neighbour staleness use the monotonic clock and arrival times, never this one.
"""

from __future__ import annotations

import math
import os
import time

ENV = "SWARM_WALL_CLOCK_OFFSET"
MAX_OFFSET = 86400.0  # s: anything larger is taken for a typo and ignored


def offset_from(text: str | None) -> float:
    """The offset ``text`` gives (0.0 when unset, unreadable, not finite or too large)."""
    try:
        value = float(text) if text else 0.0
    except ValueError:
        return 0.0
    return value if math.isfinite(value) and abs(value) <= MAX_OFFSET else 0.0


OFFSET = offset_from(os.environ.get(ENV))


def wall_clock() -> float:
    """Seconds since the epoch on this companion's (possibly offset) wall clock."""
    return time.time() + OFFSET
