"""Passing the map's obstacles: a hook after the law, the same in daemon and simulator.

Per ego, once the law has chosen a velocity:

1. **Ring radius** (before the law): the centre's arc length gives the planned radius
   (:func:`companion.mission.obstacles.ring_radius_plan`), so every vehicle, knowing the
   same map and hearing the same progress, shrinks the ring alike ahead of a gate.
2. **Boundary following**: near an obstacle's margin that lies in the straight way to the
   vehicle's slot, the part of the velocity heading into it is turned along its boundary,
   to the side the velocity already leans to (counter-clockwise when it heads straight
   in), so a vehicle whose slot lies beyond a small obstacle slides around it instead of
   stopping behind it (the paper's left- or right-hand rule, chosen per vehicle, no
   leader needed). A slot in plain view is flown to straight.
3. **Passing** (before the law): a vehicle an obstacle deflects (within the follow
   distance of a margin and off its slot, or that margin in the way to its looked-ahead
   slot; within the excuse distance of any margin) is *excused*: every view's formed test
   leaves its radius and spacing out (:func:`passing`, evaluated alike for the ego and for
   each neighbour from what it published), so its errors never hold the swarm's progress:
   the ring passes and re-forms. Without it a fleet stood 22–70 s with a slot inside the
   margin, its vehicle unable to reach it and every view unformed until the ring rotated.
4. **Guard**: the law's separation guard again, with every piece of every obstacle near
   enough to matter as one more neighbour, at its margin. Convex pieces and the guard's
   half bound keep every vehicle outside every margin; the neighbours stay in the same
   guard, so the separation guarantee holds as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.law.params import DistributedParams
from companion.law.separation import separation_guard, stale_margin
from companion.mission.obstacles import (
    AvoidanceSpec,
    ObstacleMap,
    ObstacleSpec,
    RadiusPlan,
    ring_radius_plan,
)
from companion.mission.path import Path
from companion.safety import Obstacles

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

PLAN_STEP = 5.0  # m of arc length between radius samples


@dataclass(frozen=True)
class ObstaclePlan:
    """The compiled map, the radius along the path, and how to pass."""

    map: ObstacleMap
    radius: RadiusPlan
    spec: AvoidanceSpec


def obstacle_plan(
    path: Path, specs: list[ObstacleSpec], spec: AvoidanceSpec, radius: float
) -> ObstaclePlan | None:
    """The plan for a mission, None without obstacles."""
    if not specs:
        return None
    omap = ObstacleMap.build(list(specs))
    s = np.unique(np.append(np.arange(0.0, path.length, PLAN_STEP), path.length))
    return ObstaclePlan(omap, ring_radius_plan(path.point(s), s, omap, radius, spec), spec)


def passing(plan: ObstaclePlan, pos: FloatArray, slot: FloatArray, ahead: FloatArray) -> BoolArray:
    """Per vehicle at ``pos`` (P, 2) with its ``slot`` (P, 2) and the slot's look-ahead
    ``ahead`` (P, 2, as in boundary following): whether an obstacle deflects it (step 3).
    Within the excuse distance of a margin: always; within the follow distance: while the
    vehicle is off its slot by more than the excuse offset (held back or turned aside, and
    catching up), or a margin near it lies in the straight way to its looked-ahead slot.
    Non-finite: False."""
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    slot = np.asarray(slot, dtype=float).reshape(-1, 2)
    spec, omap = plan.spec, plan.map
    ok = np.isfinite(pos).all(axis=1)
    clear = np.full(len(pos), np.inf)
    clear[ok] = omap.clearance(pos[ok])
    out = clear < spec.excuse_distance
    near = ~out & (clear < spec.follow_distance) & np.isfinite(slot).all(axis=1)
    off = np.hypot(*(pos - slot).T) > spec.excuse_offset
    out |= near & off
    cand = np.flatnonzero(near & ~off)
    target = slot + np.asarray(ahead, dtype=float).reshape(-1, 2)
    if cand.size and len(omap.disc_radius):  # discs at once: the segment to the slot
        a, ab = pos[cand], target[cand] - pos[cand]
        rel = omap.disc_centre[None] - a[:, None]  # (P, C, 2)
        length2 = np.maximum((ab * ab).sum(axis=1), 1e-12)[:, None]
        t = np.clip((rel @ ab[:, :, None])[..., 0] / length2, 0.0, 1.0)
        miss = rel - t[..., None] * ab[:, None]
        reach = omap.disc_radius + omap.disc_margin
        close = np.hypot(rel[..., 0], rel[..., 1]) - reach < spec.follow_distance
        out[cand] = (close & (np.hypot(miss[..., 0], miss[..., 1]) < reach)).any(axis=1)
    if len(omap.seg_margin):  # polygons, one vehicle at a time
        n_disc = len(omap.disc_radius)
        for p in cand[~out[cand]]:
            offsets, margins = omap.nearest(pos[p])
            close = np.hypot(offsets[:, 0], offsets[:, 1]) - margins < spec.follow_distance
            out[p] = bool((close & omap.blocks(pos[p], target[p]))[n_disc:].any())
    return out


def follow_boundary(
    vx: float, vy: float, offsets: FloatArray, margins: FloatArray, follow: float
) -> tuple[float, float]:
    """Step 2 for one ego: pieces at ``offsets`` (M, 2), nearest first."""
    dist = np.hypot(offsets[:, 0], offsets[:, 1])
    for j in np.argsort(dist):
        d = float(dist[j])
        if d <= 1e-9:
            continue
        nx, ny = offsets[j, 0] / d, offsets[j, 1] / d
        inward = vx * nx + vy * ny
        w = min(max(1.0 - (d - float(margins[j])) / follow, 0.0), 1.0)
        if inward <= 0.0 or w <= 0.0:
            continue
        side = 1.0 if nx * vy - ny * vx >= 0.0 else -1.0
        turn = w * inward
        vx += -turn * nx - side * turn * ny
        vy += -turn * ny + side * turn * nx
    return vx, vy


def avoid_obstacles(
    pos: FloatArray,
    velocity: FloatArray,
    nbr_pos: FloatArray,
    nbr_valid: BoolArray,
    nbr_age: FloatArray,
    plan: ObstaclePlan,
    params: DistributedParams,
    dt: float,
    slot: FloatArray | None = None,
) -> tuple[FloatArray, BoolArray]:
    """Steps 2 and 4 for every ego (B): the velocity (B, 2) and whether it changed (B,).

    ``nbr_pos`` (B, K, 2) are the neighbours where the law saw them (extrapolated);
    ``slot`` (B, 2) where each ego heads (its slot, looking ahead along the centre's
    motion): only the pieces in the straight way to it are followed around (None or NaN:
    every near piece). A slot in plain view next to a
    margin is flown to straight, the guard alone keeping the margin; turning that approach
    aside held the vehicle off its slot and its ring unformed (the 10-vehicle fleet of a
    15 m ring stalled at the first path point, its slot 4 m from a margin).
    """
    a_max = math.inf if params.a_max is None else params.a_max
    v_max = params.v_max
    reach = plan.spec.follow_distance + 2.0 * v_max * dt
    comm = params.comm_range * (1.0 + params.range_tolerance)
    out = np.array(velocity, dtype=float, copy=True)
    changed = np.zeros(len(out), dtype=bool)
    ok = np.isfinite(pos).all(axis=1) & np.isfinite(out).all(axis=1)
    ok[ok] = plan.map.clearance(pos[ok]) < reach  # the rest are far from every margin
    for b in np.flatnonzero(ok):
        offsets, margins = plan.map.nearest(pos[b])
        near = np.hypot(offsets[:, 0], offsets[:, 1]) - margins < reach
        if not near.any():
            continue
        offsets, margins = offsets[near], margins[near]
        vx, vy = float(out[b, 0]), float(out[b, 1])
        follow = near.copy()
        if slot is not None and np.isfinite(slot[b]).all():
            follow &= plan.map.blocks(pos[b], slot[b])
        if follow.any():
            f = follow[near]
            vx, vy = follow_boundary(vx, vy, offsets[f], margins[f], plan.spec.follow_distance)
        rel = nbr_pos[b] - pos[b]
        usable = nbr_valid[b] & np.isfinite(rel).all(axis=1)
        usable &= np.hypot(rel[:, 0], rel[:, 1]) <= comm
        nbr_margin = [
            params.safety_distance + stale_margin(float(a), a_max, v_max)
            for a in nbr_age[b][usable]
        ]
        gx, gy, _ = separation_guard(
            vx, vy,
            np.ascontiguousarray(np.concatenate([rel[usable], offsets])),
            np.ascontiguousarray(np.concatenate([np.array(nbr_margin, dtype=float), margins])),
            a_max, dt, v_max, params.response_lag, params.report_age,
        )  # fmt: skip
        changed[b] = (gx, gy) != (out[b, 0], out[b, 1])
        out[b] = gx, gy
    return out, changed


def with_map(
    obstacles: Obstacles, plan: ObstaclePlan | None, pos: FloatArray, safety_distance: float
) -> Obstacles:
    """The safety filter's obstacles plus the map's pieces near ``pos`` (north, east), each
    kept at exactly its own margin, as the law keeps it (the filter adds ``safety_distance``
    to every extra margin, so a piece's extra margin is its margin less that, even below
    zero: a filter stricter than the law would hold a vehicle the law slides along it)."""
    if plan is None:
        return obstacles
    offsets, margins = plan.map.nearest(np.asarray(pos[:2], dtype=float))
    near = np.hypot(offsets[:, 0], offsets[:, 1]) - margins < plan.spec.follow_distance * 4
    return Obstacles(
        np.concatenate([obstacles.offsets.reshape(-1, 2), offsets[near]]),
        np.concatenate([obstacles.margins, margins[near] - safety_distance]),
    )
