"""When each relayed chunk goes out, pure: one heap for every direction of every link.

:class:`DelayLine` holds the chunks a relay received, each due ``delay`` s after it
arrived, and hands them back in order per direction once due. One heap entry per chunk
(due time, arrival number), so chunks of one direction leave in the order they came and a
relay needs no task or timer per direction. :func:`wake_at` rounds the next due time up
to a multiple of ``tick``: every chunk due within one tick goes out in one wake-up (a
delay at most ``tick`` longer than asked, never shorter).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Hashable
from typing import Generic, TypeVar

K = TypeVar("K", bound=Hashable)


class DelayLine(Generic[K]):
    """Chunks keyed by direction ``K``, each due ``delay`` s after :meth:`push`."""

    def __init__(self, delay: float) -> None:
        if not delay >= 0.0:
            raise ValueError(f"delay {delay} s is not ≥ 0")
        self.delay = delay
        self._heap: list[tuple[float, int, K, bytes]] = []
        self._count = 0
        self.held = 0  # bytes held now

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, key: K, now: float, data: bytes) -> float:
        """``data`` arrived for direction ``key`` at ``now``; when it is due. Empty
        ``data`` is the direction's end (it leaves after what came before it)."""
        due = now + self.delay
        heapq.heappush(self._heap, (due, self._count, key, data))
        self._count += 1
        self.held += len(data)
        return due

    def next_due(self) -> float | None:
        return self._heap[0][0] if self._heap else None

    def pop_due(self, now: float) -> dict[K, list[bytes]]:
        """Every chunk due at ``now``, per direction in arrival order (directions in the
        order their first due chunk arrived)."""
        out: dict[K, list[bytes]] = {}
        while self._heap and self._heap[0][0] <= now:
            _, _, key, data = heapq.heappop(self._heap)
            out.setdefault(key, []).append(data)
            self.held -= len(data)
        return out

    def drop(self, key: K) -> None:
        """Forget every chunk of direction ``key`` (its connection is gone)."""
        kept = [e for e in self._heap if e[2] != key]
        if len(kept) != len(self._heap):
            self.held = sum(len(e[3]) for e in kept)
            heapq.heapify(kept)
            self._heap = kept


def wake_at(due: float | None, tick: float) -> float:
    """When a relay wakes for chunks due at ``due``: rounded up to a multiple of ``tick``
    (``tick`` 0: exactly then); never (``inf``) with nothing due."""
    if due is None:
        return math.inf
    if tick <= 0.0:
        return due
    return math.ceil(due / tick) * tick
