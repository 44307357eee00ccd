"""One companion's sensed obstacles: sense, hear the neighbours, plan, share.

The daemon's side of :mod:`companion.mission.sensing` (no I/O: the daemon passes in what
the bus delivered and publishes what :meth:`SensedShare.outgoing` returns). What a
neighbour shares is taken only while its latest state lies within Rc of us, as the
offline simulator delivers it; everything known is shared on (so what one vehicle saw
reaches the whole connected swarm, hop by hop), at ``SHARE_PERIOD`` and at once when
something new is learnt.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from companion.law.params import DistributedParams
from companion.mission.avoidance import ObstaclePlan
from companion.mission.path import Path
from companion.mission.sensing import KnownObstacles, PlanCache, Sensed, SensedWorld
from companion.mission.spec import MissionSpec

SHARE_PERIOD = 0.5  # s between two shares when nothing new is learnt


class SensedShare:
    """What one vehicle knows of the sensed obstacles, and the plan it flies by."""

    def __init__(self, mission: MissionSpec, path: Path, law: DistributedParams) -> None:
        if mission.sensing is None:
            raise ValueError("SensedShare needs mission.sensing")
        self.world = SensedWorld(mission.obstacles)
        self.range = mission.sensing.range
        self.reach = law.comm_range * (1.0 + law.range_tolerance)
        self.known = KnownObstacles()
        self._cache = PlanCache(path, mission.map_obstacles(), mission.avoidance, law.radius)
        self._next_share = -math.inf
        self._fresh = False  # something new since the last share

    def sense(self, pos: np.ndarray, wall: float) -> int:
        """What the (simulated) sensor sees from ``pos`` (north, east, …) at wall-clock
        ``wall``; how many obstacles are new."""
        new = self.known.add_all(self.world.sensed(np.asarray(pos[:2], dtype=float),
                                                   self.range, wall))  # fmt: skip
        self._fresh |= new > 0
        return new

    def hear(
        self, shared: Mapping[int, list[Sensed]], distance: Callable[[int], float | None]
    ) -> int:
        """Take what the senders within Rc share (``distance``: ours to a sender's latest
        state, None when unknown); how many obstacles are new."""
        new = 0
        for vid, items in shared.items():
            d = distance(vid)
            if d is not None and d <= self.reach:
                new += self.known.add_all(items)
        self._fresh |= new > 0
        return new

    def plan(self) -> ObstaclePlan | None:
        """The map plus what we know."""
        return self._cache.plan(self.known.ids(), self.known.specs())

    def outgoing(self, now: float) -> list[Sensed] | None:
        """What to share at monotonic ``now`` (None: not yet)."""
        if not len(self.known) or (not self._fresh and now < self._next_share):
            return None
        self._fresh, self._next_share = False, now + SHARE_PERIOD
        return self.known.items()
