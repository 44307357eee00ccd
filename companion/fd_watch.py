"""Whether this process is (nearly) out of file descriptors, looked at once a second.

A companion out of descriptors in flight cannot take a link from a peer that (re)dials it
(Zenoh's accept fails), nor dial one, nor re-open its session: a restarted neighbour then
hears neither it nor it the neighbour, each flies a ring without the other, and both take
the same slot (session 14: 0.15 m apart, tests/unit/test_fd_watch.py). Zenoh says nothing
that reaches us, so we count our own: within ``SPARE`` of the soft limit is short. The
daemon then holds as for untrustworthy data ("out of file descriptors"), logs the shortage
once and when it ends, and counts it (``fd_short``).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import Counter
from collections.abc import Callable

from swarm_common.fd_limit import OUT_OF_DESCRIPTORS, open_file_limit

log = logging.getLogger("companion")

SPARE = 8  # descriptors within the limit that count as short: a link needs one or two
EVERY = 1.0  # s between looks (a look lists /proc/self/fd: ~1 µs a descriptor, shared)
REASON = "out of file descriptors"


AT_LIMIT = 1 << 30  # what a listing that itself found no descriptor free counts as


def open_descriptors() -> int | None:
    """How many descriptors this process holds (None: not knowable here; ``AT_LIMIT`` when
    listing them, which needs one, finds none free)."""
    for folder in ("/proc/self/fd", "/dev/fd"):
        try:
            return len(os.listdir(folder)) - 1  # the listing's own
        except OSError as err:
            if err.errno in OUT_OF_DESCRIPTORS:
                return AT_LIMIT
    return None


class SharedCount:
    """:func:`open_descriptors` at most once an ``EVERY`` for the whole process: packed
    companions count the same descriptors, and a listing costs ~1 µs a descriptor."""

    def __init__(self, count: Callable[[], int | None] = open_descriptors) -> None:
        self._count = count
        self._lock = threading.Lock()
        self._at, self._value = -float("inf"), None  # type: tuple[float, int | None]

    def __call__(self) -> int | None:
        with self._lock:
            now = time.monotonic()
            if now - self._at >= EVERY:
                self._at, self._value = now, self._count()
            return self._value


process_descriptors = SharedCount()


class FdWatch:
    """Looks at most every ``EVERY`` s; :meth:`short` is the reason to hold, or None."""

    def __init__(
        self,
        name: str,
        counters: Counter[str],
        count: Callable[[], int | None] = process_descriptors,
        limit: Callable[[], int] = open_file_limit,
    ) -> None:
        self.name, self.counters = name, counters
        self.count, self.limit = count, limit
        self._next = -float("inf")
        self._short: str | None = None

    def short(self, now: float) -> str | None:
        if now < self._next:
            return self._short
        self._next = now + EVERY
        held, limit = self.count(), self.limit()
        short = held is not None and limit > 0 and held + SPARE >= limit
        if short and self._short is None:
            self.counters["fd_short"] += 1
            said = "none free" if held == AT_LIMIT else f"{held} open"
            log.error("%s: %s (%s, limit %d): new links to peers cannot be made, so a "
                      "restarted neighbour may be unheard; holding until descriptors come back",
                      self.name, REASON, said, limit)  # fmt: skip
        elif not short and self._short is not None:
            log.warning("%s: file descriptors back (%s open, limit %d)", self.name, held, limit)
        self._short = REASON if short else None
        return self._short
