"""Separation: a barrier repulsion force, and a velocity guard that enforces the minimum.

The guard is what guarantees separation. Each vehicle takes half of the responsibility for
each pair: it bounds its own speed toward a neighbour by a function of the margin
``m = D − d_s`` such that two vehicles that both obey it stop before ``d_s``, under this
model of the vehicle (docs/law.md, "Separation guard", derives it):

* the autopilot tracks a velocity setpoint to first order, ``v̇ = (c − v)/τ`` (``lag``,
  PX4 ≈ 0.3 s), its acceleration capped at ``a_max`` (``inf``: no cap);
* the setpoint is held for one control period ``dt``, computed from a state ``age``
  seconds old, so it acts up to ``L = age + dt`` after the state it was computed from.

Each commands at most ``C`` of the margin less what the pair may close over the delay,
``C(m − 2·L·V(m))``, where the pair's actual speed keeps below the curve ``V(m) = m/κ``
up to the knee ``m = a_max·κ²/2`` and ``√(a_max·m − a_max²·κ²/4)`` beyond, and
``C = V − τ·dV²/dm`` keeps it there (``κ`` from :func:`lag_slope`; ``4τ`` without delay);
never more than ``m/(2·dt)``. With ``τ = 0`` the setpoint acts at once and is not delayed
by its hold (``L = age``); with ``τ = 0`` and ``age = 0`` it is the former bound
``min(m/(2·dt), √(a_max·m))``. Inside ``d_s`` the bound turns negative: the vehicle must
move away. The daemon's safety filter uses the same guard as
its separation override.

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
def lag_slope(lag: float, delay: float) -> float:
    """``κ``: the guard's invariant curve starts as ``V = m/κ``; the ``κ`` that allows the
    fastest approach with lag τ and delay L, ``2(L + τ) + 2·√(L² − L·τ + τ²)``."""
    return 2.0 * (delay + lag) + 2.0 * math.sqrt(delay * delay - delay * lag + lag * lag)


@kernel
def lag_speed(margin: float, a_max: float, kappa: float) -> float:
    """``V(m)``: the largest actual speed toward a neighbour at ``margin`` the pair keeps to:
    ``m/κ`` up to the knee ``a_max·κ²/2``, ``√(a_max·m − a_max²·κ²/4)`` beyond."""
    if margin <= 0.0:
        return 0.0
    if margin <= 0.5 * a_max * kappa * kappa:
        return margin / kappa
    return math.sqrt(a_max * margin - 0.25 * a_max * a_max * kappa * kappa)


@kernel
def lag_command(margin: float, a_max: float, lag: float, kappa: float) -> float:
    """``C(m) = V − τ·dV²/dm``: the largest setpoint that keeps the actual speed below
    :func:`lag_speed` (negative below zero: back off)."""
    if margin <= 0.5 * a_max * kappa * kappa:
        return margin * (kappa - 2.0 * lag) / (kappa * kappa)
    return lag_speed(margin, a_max, kappa) - a_max * lag


@kernel
def _bound(
    d: float,
    safety_distance: float,
    a_max: float,
    dt: float,
    v_max: float,
    lag: float,
    age: float,
) -> float:
    """Largest speed toward a neighbour at distance ``d`` that keeps this vehicle's half."""
    margin = d - safety_distance
    bound = margin / (2.0 * dt)
    age = max(age, 0.0)
    if margin > 0.0 and lag <= 0.0 and age <= 0.0:
        if math.isfinite(a_max):  # an instant autopilot: the braking curve
            bound = min(bound, math.sqrt(a_max * margin))
    elif margin > 0.0:
        delay = age + (dt if lag > 0.0 else 0.0)
        kappa = lag_slope(lag, delay)
        closing = 2.0 * delay * lag_speed(margin, a_max, kappa)
        bound = min(bound, lag_command(margin - closing, a_max, lag, kappa))
    return max(bound, -v_max)


@kernel
def stale_margin(age: float, a_max: float, v_max: float) -> float:
    """How far a neighbour extrapolated from ``age`` seconds ago may be from where it is:
    its velocity can have changed by at most ``min(2·v_max, a_max·age)`` meanwhile."""
    if not (age > 0.0):
        return 0.0
    return min(2.0 * v_max, a_max * age) * age


@kernel
def _worst_violation(
    vx: float, vy: float, nx: FloatArray, ny: FloatArray, bound: FloatArray
) -> float:
    worst = 0.0
    for j in range(nx.shape[0]):
        worst = max(worst, vx * nx[j] + vy * ny[j] - bound[j])
    return worst


@kernel
def separation_guard(
    vx: float,
    vy: float,
    offsets: FloatArray,
    safety_distance: FloatArray,
    a_max: float,
    dt: float,
    v_max: float,
    lag: float,
    age: float,
) -> tuple[float, float, bool]:
    """The velocity closest to (vx, vy) that keeps every pair's half bound: (vx, vy, changed).

    Each neighbour j, with its own safety distance (the minimum plus any margin for stale
    data), gives a half-plane ``v·n_j ≤ b_j`` (n_j toward it). Only bounds below
    ``v_max`` can bind. The closest feasible velocity is the wanted one, its projection onto
    one boundary line, or the crossing of two, so all of those are tried and the nearest
    feasible one kept; if none is (squeezed inside d_s from opposite sides), the one with
    the smallest violation. ``a_max = inf`` drops the braking bound; ``lag`` (τ, s) and
    ``age`` (s) are the autopilot's lag and the ego state's age (module docstring).
    """
    m = offsets.shape[0]
    nx = np.empty(m)
    ny = np.empty(m)
    bound = np.empty(m)
    k = 0
    for j in range(m):
        d = math.hypot(offsets[j, 0], offsets[j, 1])
        if d <= 1e-9:
            continue
        b = _bound(d, safety_distance[j], a_max, dt, v_max, lag, age)
        if b >= v_max:
            continue  # cannot bind: no command is faster than v_max
        nx[k], ny[k], bound[k] = offsets[j, 0] / d, offsets[j, 1] / d, b
        k += 1
    nx, ny, bound = nx[:k], ny[:k], bound[:k]
    tol = 1e-9
    if _worst_violation(vx, vy, nx, ny, bound) <= tol:
        return vx, vy, False
    best_x, best_y = 0.0, 0.0
    best_cost = math.inf
    least_x, least_y = 0.0, 0.0
    least_violation = math.inf
    for a in range(k):
        for c in range(a, k):
            if c == a:  # projection onto line a
                excess = vx * nx[a] + vy * ny[a] - bound[a]
                px, py = vx - excess * nx[a], vy - excess * ny[a]
            else:  # crossing of lines a and c
                det = nx[a] * ny[c] - ny[a] * nx[c]
                if abs(det) < 1e-12:
                    continue
                px = (bound[a] * ny[c] - ny[a] * bound[c]) / det
                py = (nx[a] * bound[c] - bound[a] * nx[c]) / det
            violation = _worst_violation(px, py, nx, ny, bound)
            cost = (px - vx) ** 2 + (py - vy) ** 2
            if violation <= tol and cost < best_cost:
                best_x, best_y, best_cost = px, py, cost
            if violation < least_violation or (violation == least_violation and cost < best_cost):
                least_x, least_y, least_violation = px, py, violation
    if best_cost == math.inf:
        best_x, best_y = least_x, least_y
    best_x, best_y = clamp_speed(best_x, best_y, v_max)
    return best_x, best_y, True
