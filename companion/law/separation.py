"""Separation: a barrier repulsion force, and a velocity guard that enforces the minimum.

The guard is the part that guarantees separation. Each vehicle takes half of the
responsibility for each pair: it limits its own speed toward a neighbour to
``min((D − d_s)/(2·dt), sqrt(a_max·(D − d_s)))``. If both obey, the gap cannot close below
``d_s`` in one control period, and each can always brake in time at ``a_max``. Inside
``d_s`` the bound turns negative and the vehicle must move away. The same guard is the
separation override of the daemon's safety filter.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from companion.law.speed import clamp_speed

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def repulsion_force(
    offsets: FloatArray, valid: BoolArray, safety_distance: float, influence: float, gain: float
) -> FloatArray:
    """Sum over neighbours closer than ``influence`` of a force pushing the ego away.

    ``offsets`` (B, K, 2) are neighbour minus ego positions. The magnitude is
    ``gain·(influence/D − 1)``: zero at ``influence``, ``gain`` at ``influence/2`` and growing
    without bound as D → 0 (capped for coincident vehicles, whose direction is taken from
    the index so that the two push apart).
    """
    dist = np.hypot(offsets[..., 0], offsets[..., 1])
    near = valid & (dist < influence)
    safe = np.maximum(dist, 1e-3 * safety_distance)
    mag = np.where(near, gain * (influence / safe - 1.0), 0.0)
    direction = np.where(
        (dist > 1e-9)[..., None], -offsets / np.maximum(dist, 1e-12)[..., None], _tiebreak(offsets)
    )
    return np.asarray((direction * mag[..., None]).sum(axis=1), dtype=np.float64)


def _tiebreak(offsets: FloatArray) -> FloatArray:
    """A fixed unit direction per neighbour slot for coincident vehicles."""
    K = offsets.shape[1]
    angle = np.arange(K) * 2.399963  # golden angle: distinct directions per slot
    return np.broadcast_to(np.stack([np.cos(angle), np.sin(angle)], axis=-1), offsets.shape)


def separation_guard(
    velocity: FloatArray,
    offsets: FloatArray,
    valid: BoolArray,
    safety_distance: float,
    a_max: float | None,
    dt: float,
    v_max: float,
    passes: int = 4,
) -> tuple[FloatArray, BoolArray]:
    """Project each ego's velocity so that it respects its half of every pair's bound.

    Returns the guarded velocities and, per ego, whether the guard changed anything.
    Each pass projects onto the most violated constraint; a few passes settle the
    handful of neighbours that can be close at once.
    """
    dist = np.hypot(offsets[..., 0], offsets[..., 1])
    considered = valid & (dist > 1e-9)
    unit = offsets / np.maximum(dist, 1e-12)[..., None]  # toward the neighbour
    margin = dist - safety_distance
    bound = margin / (2.0 * dt)
    if a_max is not None:
        brake = np.sqrt(a_max * np.maximum(margin, 0.0))
        bound = np.where(margin > 0.0, np.minimum(bound, brake), bound)
    bound = np.maximum(bound, -v_max)
    v = velocity.copy()
    changed = np.zeros(v.shape[0], dtype=bool)
    rows = np.arange(v.shape[0])
    for _ in range(passes):
        closing = np.einsum("bkd,bd->bk", unit, v)
        violation = np.where(considered, closing - bound, -np.inf)
        worst = np.argmax(violation, axis=1)
        amount = violation[rows, worst]
        hit = amount > 1e-12
        if not hit.any():
            break
        v = v - np.where(hit, amount, 0.0)[:, None] * unit[rows, worst]
        changed |= hit
    return clamp_speed(v, v_max), changed
