"""The neighbour table: the newest state per vehicle, its age, and the law's view of it.

Ages are on the receiver's monotonic clock (the sender's stamp is informational), so clock
differences between machines never make data look fresh. A message older than the newest
one held for its sender (same boot, lower or equal sequence) is a replay and is refused.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from companion.bus.codec import StateMsg
from companion.law.types import Neighbours


class Entry(NamedTuple):
    msg: StateMsg
    received: float  # receiver's monotonic time


class NeighbourTable:
    """Latest state of every other vehicle heard from."""

    def __init__(
        self, own_id: int, stale_after: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.own_id = own_id
        self.stale_after = stale_after
        self.clock = clock
        self._latest: dict[int, Entry] = {}
        self.counters: Counter[str] = Counter()

    def update(self, msg: StateMsg) -> bool:
        """Keep ``msg`` if it is newer than what is held for its sender."""
        if msg.vehicle == self.own_id:
            self.counters["own_echo"] += 1
            return False
        held = self._latest.get(msg.vehicle)
        if held is not None and held.msg.boot == msg.boot and msg.seq <= held.msg.seq:
            self.counters["replayed"] += 1
            return False
        self._latest[msg.vehicle] = Entry(msg, self.clock())
        self.counters["accepted"] += 1
        return True

    def remove(self, vehicle: int) -> None:
        """Forget a vehicle (its liveliness token went away)."""
        if self._latest.pop(vehicle, None) is not None:
            self.counters["left"] += 1

    def fresh(self) -> list[Entry]:
        """Entries younger than ``stale_after``; older ones are dropped."""
        now = self.clock()
        for vid in [v for v, e in self._latest.items() if now - e.received > self.stale_after]:
            del self._latest[vid]
            self.counters["stale_dropped"] += 1
        return list(self._latest.values())

    def law_view(
        self, extrapolate: bool = True, only: set[int] | None = None
    ) -> tuple[Neighbours, list[Entry]]:
        """The fresh neighbours (those in ``only``, if given) as the law's (1, K) batch.

        Horizontal swarm frame.

        Positions are advanced by velocity × age when ``extrapolate``; ``age`` is passed on
        so that the separation guard can widen its margin. The range filter (Rc) is the
        law's own.
        """
        entries = [e for e in self.fresh() if only is None or e.msg.vehicle in only]
        now = self.clock()
        k = len(entries)
        pos = np.array([e.msg.pos[:2] for e in entries], dtype=np.float64).reshape(1, k, 2)
        vel = np.array([e.msg.vel[:2] for e in entries], dtype=np.float64).reshape(1, k, 2)
        age = np.maximum(0.0, now - np.array([e.received for e in entries])).reshape(1, k)
        ids = np.array([e.msg.vehicle for e in entries], dtype=np.int64).reshape(1, k)
        if extrapolate:
            pos = pos + vel * age[..., None]
        return Neighbours(pos, vel, ids, np.ones((1, k), dtype=bool), age), entries
