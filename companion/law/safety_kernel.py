"""The safety filter's arithmetic in one compiled call (:meth:`companion.safety.SafetyFilter
.filter`): each neighbour's margin for its stale state, the obstacles' own margins, the
separation guard, then the acceleration limit and the speed cap.

The same operations in the same order as the numpy and per-kernel form it replaces (held to
it bit for bit by tests/unit/test_tick_forms.py): one compiled call instead of a numpy
expression per step and three kernel calls from Python, on the tick's one ego.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from companion.law.jit import kernel
from companion.law.separation import separation_guard, stale_margin
from companion.law.speed import clamp_speed, limit_acceleration

FloatArray = NDArray[np.float64]


@kernel
def guard_and_caps(
    vx: float,
    vy: float,
    nbr_offsets: FloatArray,
    nbr_ages: FloatArray,
    obstacle_offsets: FloatArray,
    obstacle_margins: FloatArray,
    reach: float,
    a_max: float,
    v_max: float,
    dt: float,
    lag: float,
    own_age: float,
    base_x: float,
    base_y: float,
) -> tuple[float, float, bool, float, float]:
    """(guarded vx, vy, whether the guard changed them, then limited and capped vx, vy).

    ``nbr_offsets`` (K, ≥ 2) north and east first, ``nbr_ages`` (K,) s; each neighbour is
    kept ``reach`` plus what its state's age may hide (the law's own
    :func:`~companion.law.separation.stale_margin`) away; each obstacle (M, 2) ``reach``
    plus its margin. ``own_age`` is the ego state's age for the guard; ``base_*`` where
    the acceleration limit starts from."""
    k_n = nbr_offsets.shape[0]
    n = k_n + obstacle_offsets.shape[0]
    if (
        nbr_ages.shape[0] != k_n or obstacle_margins.shape[0] != obstacle_offsets.shape[0]
        or (k_n and nbr_offsets.shape[1] < 2) or (n > k_n and obstacle_offsets.shape[1] < 2)
    ):  # fmt: skip
        # Compiled code does not check its indices: a short array would be read past its end.
        raise ValueError("guard: one age per neighbour and one margin per obstacle, 2 columns")
    changed = False
    if n > 0:
        offsets = np.empty((n, 2))
        margins = np.empty(n)
        for j in range(k_n):
            offsets[j, 0], offsets[j, 1] = nbr_offsets[j, 0], nbr_offsets[j, 1]
            margins[j] = reach + stale_margin(nbr_ages[j], a_max, v_max)
        for j in range(n - k_n):
            offsets[k_n + j, 0] = obstacle_offsets[j, 0]
            offsets[k_n + j, 1] = obstacle_offsets[j, 1]
            margins[k_n + j] = reach + obstacle_margins[j]
        gx, gy, changed = separation_guard(vx, vy, offsets, margins, a_max, dt, v_max, lag, own_age)
        if changed:
            vx, vy = gx, gy
    lx, ly = limit_acceleration(vx, vy, base_x, base_y, a_max, dt)
    lx, ly = clamp_speed(lx, ly, v_max)
    return vx, vy, changed, lx, ly
