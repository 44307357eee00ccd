"""Separation: a barrier repulsion force, and a velocity guard that enforces the minimum.

The guard is what guarantees separation. Each vehicle takes half of the responsibility for
each pair: it limits its own speed toward a neighbour to
``min((D − d_s)/(2·dt), sqrt(a_max·(D − d_s)))``. If both obey, the gap cannot close below
``d_s`` in one control period, and each can always brake in time at ``a_max``. Inside
``d_s`` the bound turns negative: the vehicle must move away. The daemon's safety filter
uses the same guard as its separation override.

Neighbours are given as offsets (M, 2) from the ego, already filtered to the valid ones.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.law.jit import kernel
from companion.law.speed import clamp_speed

FloatArray = NDArray[np.float64]

_GOLDEN_ANGLE = 2.399963229728653


@kernel
def repulsion_force(
    offsets: FloatArray,
    slots: NDArray[np.int64],
    safety_distance: float,
    influence: float,
    gain: float,
) -> tuple[float, float]:
    """Sum over neighbours closer than ``influence`` of a force pushing the ego away.

    The magnitude is ``gain·(influence/D − 1)``: zero at ``influence``, ``gain`` at
    ``influence/2``, growing without bound as D → 0 (capped at D = d_s/1000). Coincident
    vehicles push along a direction fixed by the neighbour's slot index, so both move.
    """
    fx = 0.0
    fy = 0.0
    floor = 1e-3 * max(safety_distance, 1e-3)
    for j in range(offsets.shape[0]):
        dx, dy = offsets[j, 0], offsets[j, 1]
        d = math.hypot(dx, dy)
        if d >= influence:
            continue
        mag = gain * (influence / max(d, floor) - 1.0)
        if d > 1e-9:
            fx -= dx / d * mag
            fy -= dy / d * mag
        else:
            angle = slots[j] * _GOLDEN_ANGLE
            fx += math.cos(angle) * mag
            fy += math.sin(angle) * mag
    return fx, fy


@kernel
def separation_guard(
    vx: float,
    vy: float,
    offsets: FloatArray,
    safety_distance: float,
    a_max: float,
    dt: float,
    v_max: float,
) -> tuple[float, float, bool]:
    """Project the velocity onto each pair's half bound; returns (vx, vy, changed).

    Four passes, each onto the most violated bound, settle the handful of neighbours that
    can be close at once. ``a_max = inf`` drops the braking bound.
    """
    m = offsets.shape[0]
    changed = False
    for _ in range(4):
        worst = -1
        worst_amount = 1e-12
        for j in range(m):
            d = math.hypot(offsets[j, 0], offsets[j, 1])
            if d <= 1e-9:
                continue
            margin = d - safety_distance
            bound = margin / (2.0 * dt)
            if margin > 0.0 and math.isfinite(a_max):
                bound = min(bound, math.sqrt(a_max * margin))
            bound = max(bound, -v_max)
            closing = (vx * offsets[j, 0] + vy * offsets[j, 1]) / d
            if closing - bound > worst_amount:
                worst_amount = closing - bound
                worst = j
        if worst < 0:
            break
        d = math.hypot(offsets[worst, 0], offsets[worst, 1])
        vx -= worst_amount * offsets[worst, 0] / d
        vy -= worst_amount * offsets[worst, 1] / d
        changed = True
    vx, vy = clamp_speed(vx, vy, v_max)
    return vx, vy, changed
