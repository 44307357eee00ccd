"""What an operator station learns of the sensed obstacles from ``swarm/<s>/sensed/<id>``.

Pure (no I/O, no clock): :class:`SensedLedger` takes each vehicle's decoded share
(:func:`companion.bus.sensed_codec.decode_sensed`) with the watcher's receive time and keeps,
per obstacle id, its geometry (the first heard), the earliest sighting any vehicle reports,
the vehicle first heard sharing it (the one that sensed it: the others learn it from it)
and who knows it now (whose latest share carries it). Each vehicle's first share of an id
is kept as a ``learnt`` event for the flight recording. Bounded: at most ``MAX_TRACKED``
ids (more are counted in :attr:`SensedLedger.refused`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from companion.mission.sensing import MAX_KNOWN, Obstacle, Sensed

MAX_TRACKED = 16 * MAX_KNOWN  # obstacle ids an operator station keeps
MAX_EVENTS = 65536  # learnt events kept undrained (the oldest go first)


@dataclass(frozen=True)
class SensedObstacle:
    """One sensed obstacle as the operator station knows it."""

    id: int
    spec: Obstacle
    seen: float  # UNIX s: the earliest sighting any vehicle reported
    first_by: int  # the vehicle first heard sharing it
    first_heard: float  # the station's monotonic time it was first heard
    known_by: frozenset[int]  # vehicles whose latest share carries it

    def to_json(self, wall_now: float) -> dict[str, Any]:
        """Geometry, who sensed it, when (UNIX s and s ago at ``wall_now``), who knows it."""
        age = wall_now - self.seen
        return {
            "id": self.id,
            **geometry(self.spec),
            "first_by": self.first_by,
            "seen_unix": round(self.seen, 3),
            "seen_ago_s": round(age, 1) if math.isfinite(age) else None,
            "known_by": sorted(self.known_by),
        }


def geometry(spec: Obstacle) -> dict[str, Any]:
    """An obstacle's shape as JSON (``kind``, ``centre``/``radius`` or ``points``, ``margin``)."""
    return spec.model_dump(mode="json", exclude={"sensed"})


def describe(g: dict[str, Any] | None) -> str:
    """A :func:`geometry` in a few words (``?`` when unknown)."""
    if not g:
        return "?"
    if g.get("kind") == "circle":
        c = g["centre"]
        return f"disc at ({c[0]:g}, {c[1]:g}), r {g['radius']:g} m, margin {g['margin']:g} m"
    return f"polygon of {len(g.get('points', []))} vertices, margin {g.get('margin', 0):g} m"


@dataclass(frozen=True)
class Learnt:
    """``vehicle`` was first heard sharing obstacle ``obstacle`` at monotonic ``t``."""

    t: float
    vehicle: int
    obstacle: int
    seen: float  # UNIX s, the sighting time it carried


class SensedLedger:
    """Every vehicle's latest share, merged per obstacle id."""

    def __init__(self, limit: int = MAX_TRACKED) -> None:
        self.limit = limit
        self.refused = 0
        self._spec: dict[int, Obstacle] = {}
        self._seen: dict[int, float] = {}
        self._first: dict[int, tuple[int, float]] = {}
        self._carries: dict[int, frozenset[int]] = {}  # vehicle → ids in its latest share
        self._learnt: set[tuple[int, int]] = set()
        self.events: deque[Learnt] = deque(maxlen=MAX_EVENTS)  # see :meth:`drain`

    def heard(self, vehicle: int, items: list[Sensed], now: float) -> None:
        """``vehicle``'s share (its whole known set) received at monotonic ``now``."""
        ids = []
        for item in items:
            if item.id not in self._spec:
                if len(self._spec) >= self.limit:
                    self.refused += 1
                    continue
                self._spec[item.id] = item.spec
                self._seen[item.id] = item.seen
                self._first[item.id] = (vehicle, now)
            else:
                self._seen[item.id] = min(self._seen[item.id], item.seen)
            ids.append(item.id)
            if (vehicle, item.id) not in self._learnt:
                self._learnt.add((vehicle, item.id))
                self.events.append(Learnt(now, vehicle, item.id, item.seen))
        self._carries[vehicle] = frozenset(ids)

    def drain(self) -> list[Learnt]:
        """The ``learnt`` events since the last call, in arrival order."""
        out = list(self.events)
        self.events.clear()
        return out

    def obstacles(self) -> list[SensedObstacle]:
        """Every obstacle heard of, by id."""
        out = []
        for i in sorted(self._spec):
            by = frozenset(v for v, ids in self._carries.items() if i in ids)
            vehicle, heard = self._first[i]
            out.append(SensedObstacle(i, self._spec[i], self._seen[i], vehicle, heard, by))
        return out
