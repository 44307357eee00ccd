"""One ego's progress along the path, compiled: a daemon's call of
:func:`companion.mission.progress.advance_progress` (B = 1).

The same operations in the same order as the batched numpy form, on floats (held to it bit
for bit by tests/unit/test_progress_one.py); Python's ``min`` and ``max`` are spelled out
(:func:`_min`, :func:`_max`: the first argument unless the second is smaller, or larger), so
NaN and signed zeros come out as they did. One compiled call replaces some forty Python
steps and the per-neighbour loop, on the tick's one ego.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.law.jit import inline_kernel, kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@inline_kernel
def _min(a: float, b: float) -> float:
    """Python's ``min(a, b)``."""
    return b if b < a else a


@inline_kernel
def _max(a: float, b: float) -> float:
    """Python's ``max(a, b)``."""
    return b if b > a else a


@kernel
def advance_one(
    phase: int,
    s0: float,
    speed0: float,
    formed: bool,
    pred: int,
    succ: int,
    nbr_formed: BoolArray,
    nbr_valid: BoolArray,
    nbr_phase: IntArray,
    nbr_s: FloatArray,
    nbr_speed: FloatArray,
    nbr_age: FloatArray,
    pace: float,
    transit_speed: float,
    transit_accel: float,
    dt: float,
    path_length: float,
    form: int,
    transit: int,
    arrived: int,
) -> tuple[int, float, float]:
    """(phase, s, speed) after one step: ``phase``… ``succ`` the ego's (row 0 of the
    batched inputs), the ``nbr_*`` its (1, K) rows, ``pace`` 0 where the batched form has
    None; ``form``, ``transit``, ``arrived`` the :class:`~companion.mission.progress.Phase`
    values. ``transit_accel`` > 0."""
    K = nbr_valid.shape[1]
    # Compiled code does not check its indices: a bad one would read past an array's end.
    if not (-1 <= pred < K and -1 <= succ < K and nbr_valid.shape[0] >= 1):
        raise ValueError("progress: pred and succ must be -1 or a neighbour slot")
    shapes = (nbr_formed.shape, nbr_phase.shape, nbr_s.shape, nbr_speed.shape, nbr_age.shape)
    for rows, slots in shapes:
        if rows < 1 or slots != K:
            raise ValueError("progress: every neighbour array of the ego's K slots")
    pred_formed = K == 0 or pred < 0 or nbr_formed[0, pred]
    succ_formed = K == 0 or succ < 0 or nbr_formed[0, succ]
    have_nbr = pred >= 0 or succ >= 0
    hood_formed = formed and have_nbr and pred_formed and succ_formed
    any_transit = False
    for k in range(K):
        if nbr_valid[0, k] and nbr_phase[0, k] >= transit:
            any_transit = True
    if phase == form and (hood_formed or any_transit):
        phase = transit
    moving = phase >= transit
    braking = math.sqrt(2.0 * transit_accel * _max(path_length - s0, 0.0))
    want = 0.0
    if moving:
        want = _min(transit_speed * (1.0 if hood_formed else pace), braking)
    bound = transit_accel * dt
    step = _min(_max(want - speed0, -bound), bound)
    speed = _max(speed0 + step, 0.0) if moving else 0.0
    s = s0 + speed * dt if moving else s0
    if K:
        best, best_least = -math.inf, 0.0
        for k in range(K):
            v_k = nbr_speed[0, k]
            age = _max(nbr_age[0, k], 0.0)
            least = _max(v_k - transit_accel * age, 0.0)
            gone = 0.5 * (v_k + least) * _min(age, v_k / transit_accel)
            in_transit = nbr_valid[0, k] and nbr_phase[0, k] >= transit
            heard = nbr_s[0, k] + gone if in_transit else -math.inf
            if heard != heard:  # numpy's argmax stops at the first NaN, which is never ahead
                best = math.nan
                break
            if heard > best or k == 0:
                best, best_least = heard, least
        if moving and best > s:
            s = best
            speed = _max(best_least, speed)
    s = _min(s, path_length)
    if moving and s >= path_length - 1e-3:
        phase, speed = arrived, 0.0
    return phase, s, speed
