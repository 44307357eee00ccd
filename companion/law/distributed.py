"""The distributed collective-motion law: each vehicle decides from what it has heard.

Per ego, one tick:

1. Neighbours: heard, fresh, finite and within the communication range Rc.
2. Ring order by bearing around the circle centre (:mod:`companion.law.ring`); target
   spacing from the number of live vehicles N: angle 2π/N, chord 2R·sin(π/N).
3. Guidance F_G toward the ego's own slot on the evenly spaced ring, the slot being where
   the heard vehicles' bearings and ranks put it (an order-preserving assignment), plus a
   feed-forward F_ff of the centre's motion along the path (the inverse speed law at the
   centre's speed, so a vehicle on its slot flies exactly with the centre).
4. Topology F_T: a spring to the angular predecessor and successor with its zero at the
   target chord (one action function, so the equilibrium is the intended spacing), its
   attraction and repulsion sides weighted by α_A/α_R.
5. Self-adaptive weights: α on the mean neighbour distance, β on their spread, each a
   Schmitt trigger (:mod:`companion.law.adaptive`) so it cannot chatter.
6. F = F_ff + β_G·F_G + β_T·F_T + F_S (barrier repulsion inside the influence distance,
   which stops short of the target chord),
   speed ``atan(|F|)·2/π·Vmax``, acceleration limited, then the separation guard
   (:mod:`companion.law.separation`). Spring and barrier gains are capped by the control
   period so the sampled loop stays stable even at the paper's 1 s iterations.
7. Formed test from local information: the radius error of every vehicle in the ego's
   one-hop view and every angular gap between them, with hysteresis.

Pure: no I/O, no clock. The per-ego tick is compiled (:mod:`companion.law.jit`); the
daemon calls it for one vehicle, the offline simulator for the whole swarm.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.law import adaptive
from companion.law.jit import kernel
from companion.law.params import DistributedParams
from companion.law.ring import TWO_PI, counter_clockwise_order, ranks_with_unheard, ring_rotation
from companion.law.separation import repulsion_force, separation_guard, stale_margin
from companion.law.speed import clamp_speed, force_for_speed, limit_acceleration, saturate
from companion.law.types import Egos, LawOutput, LawState, Neighbours, RingTarget

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@kernel
def spring_force(dx: float, dy: float, chord: float, gain: float) -> tuple[float, float, float]:
    """Spring toward a neighbour at offset (dx, dy): ``gain·(D − chord)`` along the offset.

    Positive stretch (farther than the chord) attracts, negative repels. Returns
    (fx, fy, stretch).
    """
    d = math.hypot(dx, dy)
    stretch = gain * (d - chord)
    if d <= 1e-9:
        return 0.0, 0.0, stretch
    return dx / d * stretch, dy / d * stretch, stretch


@kernel
def _finite2(a: float, b: float) -> bool:
    return math.isfinite(a) and math.isfinite(b)


@kernel
def _ego_tick(
    b: int,
    ego_pos: FloatArray,
    ego_vel: FloatArray,
    ego_id: IntArray,
    nbr_pos: FloatArray,
    nbr_vel: FloatArray,
    nbr_id: IntArray,
    nbr_valid: NDArray[np.bool_],
    nbr_age: FloatArray,
    centre: FloatArray,
    centre_vel: FloatArray,
    n_live: IntArray,
    alpha_in: NDArray[np.int8],
    beta_in: NDArray[np.int8],
    formed_in: NDArray[np.bool_],
    p: FloatArray,
    dt: float,
    vel_out: FloatArray,
    alpha_out: NDArray[np.int8],
    beta_out: NDArray[np.int8],
    formed_out: NDArray[np.bool_],
    slot_out: FloatArray,
    radial_out: FloatArray,
    gap_out: FloatArray,
    used_out: IntArray,
    pred_out: IntArray,
    succ_out: IntArray,
    guard_out: NDArray[np.bool_],
) -> None:
    # The parameter vector, in _param_vector's order.
    R, Rc, v_max, a_max = p[0], p[1], p[2], p[3]
    d_safe, k_g, k_t, rep_gain, rep_infl = p[4], p[5], p[6], p[7], p[8]
    th_frac, release, tol_r, tol_g = p[9], p[10], p[11], p[12]
    r_floor, formed_release, range_tol = p[13], p[14], p[15]
    ex, ey = ego_pos[b, 0], ego_pos[b, 1]
    cx, cy = centre[b, 0], centre[b, 1]
    alpha_out[b], beta_out[b] = alpha_in[b], beta_in[b]
    vel_out[b, 0] = vel_out[b, 1] = 0.0
    slot_out[b, 0], slot_out[b, 1] = cx, cy
    radial_out[b] = gap_out[b] = math.nan
    used_out[b], pred_out[b], succ_out[b] = 0, -1, -1
    guard_out[b], formed_out[b] = False, False
    if not (_finite2(ex, ey) and _finite2(cx, cy)):
        return  # no trustworthy own state: command nothing
    evx, evy = ego_vel[b, 0], ego_vel[b, 1]
    if not _finite2(evx, evy):
        evx = evy = 0.0
    cvx, cvy = centre_vel[b, 0], centre_vel[b, 1]
    if not _finite2(cvx, cvy):
        cvx = cvy = 0.0

    # 1. Usable neighbours.
    K = nbr_pos.shape[1]
    idx = np.empty(K, dtype=np.int64)
    m = 0
    for k in range(K):
        if not nbr_valid[b, k]:
            continue
        nx, ny = nbr_pos[b, k, 0], nbr_pos[b, k, 1]
        if not (_finite2(nx, ny) and _finite2(nbr_vel[b, k, 0], nbr_vel[b, k, 1])):
            continue
        if math.hypot(nx - ex, ny - ey) <= Rc * (1.0 + range_tol):
            idx[m] = k
            m += 1
    idx = idx[:m]
    offsets = np.empty((m, 2))
    bearings = np.empty(m)
    radii = np.empty(m)
    ids = np.empty(m, dtype=np.int64)
    for j in range(m):
        k = idx[j]
        offsets[j, 0] = nbr_pos[b, k, 0] - ex
        offsets[j, 1] = nbr_pos[b, k, 1] - ey
        rx, ry = nbr_pos[b, k, 0] - cx, nbr_pos[b, k, 1] - cy
        bearings[j] = math.atan2(ry, rx)
        radii[j] = math.hypot(rx, ry)
        ids[j] = nbr_id[b, k]

    # 2. Ring order and target spacing.
    ego_bearing = math.atan2(ey - cy, ex - cx)
    ego_radius = math.hypot(ex - cx, ey - cy)
    order, ccw = counter_clockwise_order(ego_bearing, ego_id[b], bearings, ids)
    n = max(n_live[b], m + 1)
    rank, gaps, unheard, certain = ranks_with_unheard(order, ccw, n)
    chord = 2.0 * R * math.sin(math.pi / max(n, 2))

    # 3. Guidance to the slot, and feed-forward of the centre's motion.
    slot_bearing = ring_rotation(ego_bearing, ego_radius, bearings, radii, rank, certain, n, R)
    sx = cx + R * math.cos(slot_bearing)
    sy = cy + R * math.sin(slot_bearing)
    fgx, fgy = k_g * (sx - ex), k_g * (sy - ey)
    c_speed = math.hypot(cvx, cvy)
    ffx = ffy = 0.0
    if c_speed > 1e-12:
        f_ff = force_for_speed(c_speed, v_max)
        ffx, ffy = cvx / c_speed * f_ff, cvy / c_speed * f_ff

    # Sampled-data stability: the spring (its zigzag mode sees four times its gain) and the
    # barrier (steepest at the safety distance) are capped so each stays below half of the
    # per-step limit. At a 20 Hz loop the caps lie far above the defaults; at the paper's
    # 1 s iterations they bind.
    speed_gain = (2.0 / math.pi) * v_max * dt  # velocity step per unit force, per tick
    k_t = min(k_t, 0.5 / (4.0 * speed_gain))

    # 4. Springs to the angular predecessor and successor.
    has_succ = m > 0 and unheard[0] == 0
    has_pred = m > 0 and unheard[m] == 0
    succ = order[0] if m > 0 else -1
    pred = order[m - 1] if m > 0 else -1
    ax = ay = rx_ = ry_ = 0.0
    d_sum = d_sq = 0.0
    d_count = 0
    for which in range(2):
        j = pred if which == 0 else succ
        if (which == 0 and not has_pred) or (which == 1 and not has_succ):
            continue
        share = 0.5 if (has_pred and has_succ and pred == succ) else 1.0
        fx, fy, stretch = spring_force(offsets[j, 0], offsets[j, 1], chord, k_t)
        if stretch > 0.0:
            ax += share * fx
            ay += share * fy
        else:
            rx_ += share * fx
            ry_ += share * fy
        d = math.hypot(offsets[j, 0], offsets[j, 1])
        d_sum += d
        d_sq += d * d
        d_count += 1

    # 5. Self-adaptive weights.
    excess = math.nan
    spread = math.nan
    if d_count > 0:
        mean = d_sum / d_count
        excess = mean - chord
        spread = math.sqrt(max(d_sq / d_count - mean * mean, 0.0))
    th = th_frac * chord
    alpha = adaptive.alpha_next(alpha_in[b], excess, th, th, release)
    beta = adaptive.beta_next(beta_in[b], spread, excess, th, th, release)
    w_a, w_r = adaptive.alpha_weights(alpha)
    w_g, w_t = adaptive.beta_weights(beta)
    ftx = w_a * ax + w_r * rx_
    fty = w_a * ay + w_r * ry_

    # 6. Resultant, speed law, acceleration limit, separation guard.
    # The barrier guards close approaches; it never reaches the intended spacing, where it
    # would shift the equilibrium and, being stiff, make the ring oscillate.
    influence = max(d_safe, min(d_safe * rep_infl, 0.9 * chord))
    if d_safe > 0.0:
        rep_gain = min(rep_gain, 0.5 * d_safe * d_safe / (speed_gain * influence))
    fsx, fsy = repulsion_force(offsets, idx, d_safe, influence, rep_gain)
    vx, vy = saturate(ffx + w_g * fgx + w_t * ftx + fsx, ffy + w_g * fgy + w_t * fty + fsy, v_max)
    vx, vy = limit_acceleration(vx, vy, evx, evy, a_max, dt)
    vx, vy = clamp_speed(vx, vy, v_max)  # from an over-speed state the limit alone is not enough
    margins = np.empty(m)
    for j in range(m):
        margins[j] = d_safe + stale_margin(nbr_age[b, idx[j]], a_max, v_max)
    vx, vy, guarded = separation_guard(vx, vy, offsets, margins, a_max, dt, v_max)

    # 7. Formed test over the one-hop view, with hysteresis.
    radial = abs(ego_radius - R)
    view_radial = radial
    for j in range(m):
        view_radial = max(view_radial, abs(radii[j] - R))
    gap_err = math.nan
    if m > 0:
        g = TWO_PI / n
        worst = 0.0
        for q in range(m + 1):
            worst = max(worst, abs(gaps[q] / (1 + unheard[q]) - g))
        gap_err = worst / g
    scale = formed_release if formed_in[b] else 1.0
    formed = (
        math.isfinite(gap_err)
        and view_radial <= max(tol_r * R, r_floor) * scale
        and gap_err <= tol_g * scale
    )

    vel_out[b, 0], vel_out[b, 1] = vx, vy
    alpha_out[b], beta_out[b] = alpha, beta
    formed_out[b] = formed
    slot_out[b, 0], slot_out[b, 1] = sx, sy
    radial_out[b] = radial
    gap_out[b] = gap_err
    used_out[b] = m
    pred_out[b] = nbr_id[b, idx[pred]] if has_pred else -1
    succ_out[b] = nbr_id[b, idx[succ]] if has_succ else -1
    guard_out[b] = guarded


@kernel
def _batch_tick(
    ego_pos: FloatArray,
    ego_vel: FloatArray,
    ego_id: IntArray,
    nbr_pos: FloatArray,
    nbr_vel: FloatArray,
    nbr_id: IntArray,
    nbr_valid: NDArray[np.bool_],
    nbr_age: FloatArray,
    centre: FloatArray,
    centre_vel: FloatArray,
    n_live: IntArray,
    alpha_in: NDArray[np.int8],
    beta_in: NDArray[np.int8],
    formed_in: NDArray[np.bool_],
    p: FloatArray,
    dt: float,
    vel_out: FloatArray,
    alpha_out: NDArray[np.int8],
    beta_out: NDArray[np.int8],
    formed_out: NDArray[np.bool_],
    slot_out: FloatArray,
    radial_out: FloatArray,
    gap_out: FloatArray,
    used_out: IntArray,
    pred_out: IntArray,
    succ_out: IntArray,
    guard_out: NDArray[np.bool_],
) -> None:
    for b in range(ego_pos.shape[0]):
        _ego_tick(
            b,
            ego_pos,
            ego_vel,
            ego_id,
            nbr_pos,
            nbr_vel,
            nbr_id,
            nbr_valid,
            nbr_age,
            centre,
            centre_vel,
            n_live,
            alpha_in,
            beta_in,
            formed_in,
            p,
            dt,
            vel_out,
            alpha_out,
            beta_out,
            formed_out,
            slot_out,
            radial_out,
            gap_out,
            used_out,
            pred_out,
            succ_out,
            guard_out,
        )


def _param_vector(params: DistributedParams) -> FloatArray:
    return np.array([
        params.radius, params.comm_range, params.v_max,
        math.inf if params.a_max is None else params.a_max,
        params.safety_distance, params.guidance_gain, params.topology_gain,
        params.repulsion_gain, params.repulsion_influence, params.threshold_fraction,
        params.hysteresis_release, params.formed_radius_tol, params.formed_gap_tol,
        params.formed_radius_floor, params.formed_release, params.range_tolerance,
    ])  # fmt: skip


_PARAM_CACHE: dict[int, tuple[DistributedParams, FloatArray]] = {}


def _params(params: DistributedParams) -> FloatArray:
    hit = _PARAM_CACHE.get(id(params))
    if hit is None or hit[0] is not params:
        hit = (params, _param_vector(params))
        _PARAM_CACHE.clear()
        _PARAM_CACHE[id(params)] = hit
    return hit[1]


def _f64(a: np.ndarray) -> FloatArray:
    return np.ascontiguousarray(a, dtype=np.float64)


def distributed_step(
    egos: Egos,
    nbrs: Neighbours,
    target: RingTarget,
    state: LawState,
    params: DistributedParams,
    dt: float,
) -> LawOutput:
    """One control tick for every ego in the batch; see the module docstring."""
    B = egos.pos.shape[0]
    vel = np.empty((B, 2))
    alpha = np.empty(B, dtype=np.int8)
    beta = np.empty(B, dtype=np.int8)
    formed = np.empty(B, dtype=np.bool_)
    slot = np.empty((B, 2))
    radial = np.empty(B)
    gap = np.empty(B)
    used = np.empty(B, dtype=np.int64)
    pred = np.empty(B, dtype=np.int64)
    succ = np.empty(B, dtype=np.int64)
    guard = np.empty(B, dtype=np.bool_)
    _batch_tick(
        _f64(egos.pos), _f64(egos.vel), np.ascontiguousarray(egos.ids, dtype=np.int64),
        _f64(nbrs.pos), _f64(nbrs.vel), np.ascontiguousarray(nbrs.ids, dtype=np.int64),
        np.ascontiguousarray(nbrs.valid, dtype=np.bool_),
        np.zeros(nbrs.valid.shape) if nbrs.age is None else _f64(nbrs.age),
        _f64(target.centre), _f64(target.centre_vel),
        np.ascontiguousarray(target.n_live, dtype=np.int64),
        np.ascontiguousarray(state.alpha, dtype=np.int8),
        np.ascontiguousarray(state.beta, dtype=np.int8),
        np.ascontiguousarray(state.formed, dtype=np.bool_),
        _params(params), float(dt),
        vel, alpha, beta, formed, slot, radial, gap, used, pred, succ, guard,
    )  # fmt: skip
    return LawOutput(
        velocity=vel,
        state=LawState(alpha=alpha, beta=beta, formed=formed),
        slot=slot,
        radial_error=radial,
        gap_error=gap,
        n_used=used,
        pred_id=pred,
        succ_id=succ,
        guard_active=guard,
    )


def compile_law(params: DistributedParams, dt: float) -> None:
    """Run one empty step: loads the compiled kernel from the disk cache, or compiles it.

    A daemon calls it before its first flying tick; a launcher calls it once before it
    starts many daemons, so that they load the cache instead of all compiling at once.
    """
    none = Neighbours(
        np.zeros((1, 0, 2)), np.zeros((1, 0, 2)), np.zeros((1, 0), dtype=np.int64),
        np.zeros((1, 0), dtype=bool),
    )  # fmt: skip
    distributed_step(
        Egos(np.zeros((1, 2)), np.zeros((1, 2)), np.array([0])), none,
        RingTarget(np.zeros((1, 2)), np.zeros((1, 2)), np.array([1])), LawState.initial(1),
        params, dt,
    )  # fmt: skip
