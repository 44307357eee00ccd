"""Sensed obstacles (issue 15 §2): known only within a sensing range, shared with neighbours.

An obstacle marked ``sensed: true`` in ``mission.obstacles`` is of the world, not of the
map: a vehicle knows it once it comes within ``mission.sensing.range`` of its margin, or
once a neighbour tells it (:mod:`companion.bus.sensed_codec` on the bus, messages within
Rc offline). Its id is its index in ``mission.obstacles``. The map's obstacles stay known
to all.

- :class:`SensedWorld` is the simulated range sensor, in the daemon and offline alike (the
  config stands in for the world). A real sensor plugs in at :meth:`SensedWorld.detect`'s
  place: whatever yields :class:`Sensed` detections feeds :meth:`KnownObstacles.add`.
- :class:`KnownObstacles` is one vehicle's knowledge: deduplicated by id (the first
  geometry heard is kept, the earliest sighting time wins), at most ``MAX_KNOWN``.
- :class:`PlanCache` gives the obstacle plan (map + known) for each known set, built once:
  every vehicle that knows the same obstacles plans the same ring radius.

A sensed obstacle is passed like a mapped one once known; the velocity guard keeps its
margin from the first tick it is known, so the range must exceed the braking distance
(v²/2a plus a tick at v_max): at 5 m/s and 2 m/s², 6.25 m + 5 m.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from companion.mission.avoidance import ObstaclePlan, obstacle_plan
from companion.mission.obstacles import AvoidanceSpec, CircleObstacle, ObstacleMap, PolygonObstacle
from companion.mission.path import Path

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Obstacle = CircleObstacle | PolygonObstacle

MAX_KNOWN = 64  # sensed obstacles one vehicle keeps (and the config may hold)
MAX_SENSED_POINTS = 32  # vertices of a sensed polygon (what the wire carries)
PLAN_CACHE = 16  # known sets whose plans are kept


class SensingSpec(BaseModel):
    """``mission.sensing``: how far a vehicle senses the world's obstacles."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    range: float = Field(gt=0, le=1e5, description="m from an obstacle's margin it is sensed")


@dataclass(frozen=True)
class Sensed:
    """One sensed obstacle: its id, geometry and margin, and when it was first seen."""

    id: int
    spec: Obstacle
    seen: float  # s: sim time offline, wall clock (UNIX) in the daemon


class SensedWorld:
    """The world's sensed obstacles (from the config): the simulated range sensor."""

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        self.ids = tuple(i for i, o in enumerate(obstacles) if o.sensed)
        self.specs: dict[int, Obstacle] = {i: obstacles[i] for i in self.ids}
        self._maps = [ObstacleMap.build([obstacles[i]]) for i in self.ids]

    def __len__(self) -> int:
        return len(self.ids)

    def detect(self, pos: FloatArray, sensing_range: float) -> BoolArray:
        """Per position (P, 2) and world obstacle (in :attr:`ids` order): within
        ``sensing_range`` of its margin (P, O). A non-finite position senses nothing."""
        pos = np.asarray(pos, dtype=float).reshape(-1, 2)
        out = np.zeros((len(pos), len(self.ids)), dtype=bool)
        for j, omap in enumerate(self._maps):
            with np.errstate(invalid="ignore"):
                out[:, j] = omap.clearance(pos) <= sensing_range
        return out

    def sensed(self, pos: FloatArray, sensing_range: float, now: float) -> list[Sensed]:
        """What one position (2,) senses now."""
        hit = self.detect(pos, sensing_range)[0]
        return [Sensed(i, self.specs[i], now) for i, h in zip(self.ids, hit, strict=True) if h]


class KnownObstacles:
    """One vehicle's sensed obstacles (own and shared), by id, at most ``limit``."""

    def __init__(self, limit: int = MAX_KNOWN) -> None:
        self.limit = limit
        self.refused = 0  # new ids past the bound, counted
        self._by_id: dict[int, Sensed] = {}

    def add(self, item: Sensed) -> bool:
        """Keep ``item`` unless its id is known (then only an earlier sighting of the same
        geometry updates the time) or the set is full; True when the id is new."""
        old = self._by_id.get(item.id)
        if old is not None:
            if item.seen < old.seen and item.spec == old.spec:
                self._by_id[item.id] = Sensed(old.id, old.spec, item.seen)
            return False
        if len(self._by_id) >= self.limit:
            self.refused += 1
            return False
        self._by_id[item.id] = item
        return True

    def add_all(self, items: Iterable[Sensed]) -> int:
        """Add each; how many ids were new."""
        return sum(self.add(i) for i in items)

    def items(self) -> list[Sensed]:
        """Every known one, by id."""
        return [self._by_id[i] for i in sorted(self._by_id)]

    def ids(self) -> frozenset[int]:
        return frozenset(self._by_id)

    def specs(self) -> dict[int, Obstacle]:
        return {i: s.spec for i, s in self._by_id.items()}

    def __len__(self) -> int:
        return len(self._by_id)


class PlanCache:
    """The obstacle plan for the map plus a known set of sensed obstacles, built once per
    set (the ``PLAN_CACHE`` most recent sets are kept)."""

    def __init__(
        self, path: Path, map_obstacles: Sequence[Obstacle], spec: AvoidanceSpec, radius: float
    ) -> None:
        self._args = (path, list(map_obstacles), spec, radius)
        self._plans: OrderedDict[frozenset[int], ObstaclePlan | None] = OrderedDict()

    def plan(self, ids: frozenset[int], specs: Mapping[int, Obstacle]) -> ObstaclePlan | None:
        """The plan knowing the map and the sensed obstacles ``ids`` (geometry in ``specs``)."""
        if ids in self._plans:
            self._plans.move_to_end(ids)
            return self._plans[ids]
        path, known, spec, radius = self._args
        plan = obstacle_plan(path, [*known, *(specs[i] for i in sorted(ids))], spec, radius)
        self._plans[ids] = plan
        if len(self._plans) > PLAN_CACHE:
            self._plans.popitem(last=False)
        return plan
