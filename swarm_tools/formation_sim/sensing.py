"""Sensed obstacles offline: each vehicle senses, shares within Rc, and plans on what it knows.

The same pieces as the daemon (:mod:`companion.mission.sensing`): the world's sensor, and
the plan per known set. What a vehicle knows is a row of first-sighting times (``inf``:
unknown) over the world's sensed obstacles; it is published with the state (so it is
delayed, lost and goes stale like the state) and a receiver takes the earliest time of
every fresh sender within Rc, as the daemon adds what its neighbours publish.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.mission.avoidance import ObstaclePlan
from companion.mission.path import Path
from companion.mission.sensing import PlanCache, SensedWorld
from companion.mission.spec import MissionSpec
from swarm_tools.formation_sim.comms import Network

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass
class SimSensing:
    """Every vehicle's knowledge of the sensed obstacles, and the plans it flies by."""

    world: SensedWorld
    sensing_range: float
    reach: float  # Rc with its tolerance: who hears whom
    cache: PlanCache
    seen: FloatArray  # (N, O) first sighting (s), inf where unknown

    @classmethod
    def of(
        cls, mission: MissionSpec, path: Path, n: int, reach: float, radius: float
    ) -> SimSensing:
        world = SensedWorld(mission.obstacles)
        rng = 0.0 if mission.sensing is None else mission.sensing.range
        cache = PlanCache(path, mission.map_obstacles(), mission.avoidance, radius)
        return cls(world, rng, reach, cache, np.full((n, len(world)), np.inf))

    def update(self, t: float, idx: IntArray, pos: FloatArray, net: Network, step: int,
               dt: float, stale_after: float) -> None:  # fmt: skip
        """The egos ``idx`` sense from ``pos`` (N, 2) at time ``t``, then take what their
        fresh neighbours within Rc published."""
        if not len(self.world) or not idx.size:
            return
        hit = self.world.detect(pos[idx], self.sensing_range)
        self.seen[idx] = np.where(hit, np.minimum(self.seen[idx], t), self.seen[idx])
        if net.broadcast:
            state, _, fresh = net.sender_view(step, dt, stale_after)
            tx_pos, tx_fresh = (
                state.pos[None],
                fresh[None] & (np.arange(net.n)[None] != idx[:, None]),
            )
            tx_seen = None if state.sensed is None else state.sensed[None]
        else:
            state, _, fresh_all = net.view(step, dt, stale_after)
            tx_pos, tx_fresh = state.pos[idx], fresh_all[idx]
            tx_seen = None if state.sensed is None else state.sensed[idx]
        if tx_seen is None:
            return
        rel = tx_pos - pos[idx][:, None, :]
        near = tx_fresh & (np.hypot(rel[..., 0], rel[..., 1]) <= self.reach)
        shared = np.where(near[..., None], tx_seen, np.inf).min(axis=1)
        self.seen[idx] = np.minimum(self.seen[idx], shared)

    def groups(self, idx: IntArray) -> list[tuple[IntArray, ObstaclePlan | None]]:
        """The egos ``idx`` split by what they know, each with its plan."""
        if not len(self.world):
            return [(idx, self.cache.plan(frozenset(), {}))]
        known = np.isfinite(self.seen[idx])
        rows, inverse = np.unique(known, axis=0, return_inverse=True)
        out = []
        for g, row in enumerate(rows):
            ids = frozenset(i for i, k in zip(self.world.ids, row, strict=True) if k)
            out.append((idx[inverse.reshape(-1) == g], self.cache.plan(ids, self.world.specs)))
        return out
