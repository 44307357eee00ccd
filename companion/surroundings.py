"""Who is around us this tick: the ring members the law spaces us among, and the obstacles
the safety filter keeps us clear of.

- A **member** is a vehicle present on the bus whose fresh state says it flies the
  formation, or stopped doing so less than ``ring_grace`` ago. Present: it holds a presence
  token, or its states are fresh (younger than ``stale_after``). A token tells of a leave at
  once (a killed companion's transport closes); fresh states tell of a presence the tokens
  missed: after a 5 s freeze, two companions' fresh in-ring states once stayed obstacles to
  each other for good, their tokens lost with the expired links, and the ring stood still.
- An **obstacle** is every other vehicle we know of: a present vehicle that has been out of
  the formation for longer (holding, landing, disarmed), and every silent one, a ghost
  (:mod:`companion.ghosts`). Those far above or below us are not in the way.
- A ghost that flew the formation when last heard still counts in the ring for
  ``silent_vehicles.keep_slot`` s: the law keeps its slot empty (an unheard member). A
  partition makes each half silent to the other; were their slots given up at once, both
  halves would re-space into the same places, each blind to the other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from companion.config import CompanionConfig
from companion.ghosts import GhostModel
from companion.neighbours import Entry, NeighbourTable
from companion.safety import Obstacles, OwnState


@dataclass(frozen=True)
class Surroundings:
    members: list[Entry]  # fresh states of ring members
    n_live: int  # vehicles in the ring, us included (members we have not heard yet count)
    obstacles: Obstacles
    obstacle_ids: list[int] = field(default_factory=list)
    heard: int = 0  # others whose state is fresh, members or not


def ghost_model(cfg: CompanionConfig) -> GhostModel:
    g = cfg.silent_vehicles
    return GhostModel(coast=g.coast, drift=g.drift, max_margin=g.max_margin)


def surroundings(
    table: NeighbourTable,
    alive: frozenset[int],
    own: OwnState,
    vehicle: int,
    cfg: CompanionConfig,
    now: float,
) -> Surroundings:
    """Members and obstacles, as defined in the module docstring."""
    fresh = table.fresh()
    present = (alive | {e.msg.vehicle for e in fresh}) - {vehicle}
    members: list[Entry] = []
    out: set[int] = set()
    points: list[tuple[float, float, float, float]] = []  # north, east, down, extra margin
    left_ring = table.out_of_ring(cfg.ring_grace)
    for entry in fresh:
        vid = entry.msg.vehicle
        if vid in present and vid not in left_ring:
            members.append(entry)
            continue
        out.add(vid)
        age = max(now - entry.received, 0.0)
        p, v = entry.msg.pos, entry.msg.vel
        points.append((p[0] + v[0] * age, p[1] + v[1] * age, p[2], 0.0))
    model = ghost_model(cfg)
    ghost_ids = []
    for ghost in table.ghosts:
        n, e, d = ghost.position(now, model)
        points.append((n, e, d, ghost.margin(now, model)))
        ghost_ids.append(ghost.msg.vehicle)
    for twin in table.twins:  # a second daemon under an id (companion.twins): an obstacle
        n, e, d = twin.position(now, model)
        points.append((n, e, d, twin.margin(now, model)))
        ghost_ids.append(twin.msg.vehicle)
    near = [q for q in points if abs(q[2] - float(own.pos[2])) < cfg.safety.vertical_clearance]
    offsets = np.array([[q[0] - own.pos[0], q[1] - own.pos[1]] for q in near]).reshape(-1, 2)
    margins = np.array([q[3] for q in near], dtype=float)
    keep = cfg.silent_vehicles.keep_slot
    kept = sum(
        1 for g in table.ghosts
        if g.msg.vehicle not in present and g.msg.in_ring and now - g.since < keep
    )  # fmt: skip
    n_live = len(present - out) + 1 + kept
    obstacles = Obstacles(offsets, margins)
    return Surroundings(members, n_live, obstacles, sorted(out) + ghost_ids, len(fresh))
