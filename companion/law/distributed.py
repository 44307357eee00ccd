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
   one-hop view and every angular gap between them, with hysteresis; members the caller
   marks excused (an obstacle deflects them) are left out, as if unheard.

Pure: no I/O, no clock. The per-ego tick is compiled (:mod:`companion.law.jit`), one small
kernel per step, its parameters, inputs and outputs typed NamedTuples
(:mod:`companion.law.kernel_io`); the daemon calls it for one vehicle, the offline
simulator for the whole swarm. The step kernels are inlined into the per-ego tick and take
the arrays they read, not the NamedTuples: binding a NamedTuple of arrays to an inlined
kernel's argument counts a reference to each of its arrays (measured: 0.3 µs per ego, a
quarter of a compiled tick with no neighbours). The per-ego tick itself is a true call
(passing arguments counts no references).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

import companion.law.adaptive as adaptive
from companion.law.jit import inline_kernel, kernel
from companion.law.kernel_io import (
    KernelParams,
    TickInputs,
    TickOutputs,
    cached_kernel_params,
    law_output,
    tick_inputs,
    tick_outputs,
)
from companion.law.params import DistributedParams
from companion.law.ring import (
    TWO_PI,
    counter_clockwise_order,
    far_cosine,
    ranks_with_unheard,
    ring_rotation,
)
from companion.law.separation import repulsion_force, separation_guard, stale_margin
from companion.law.speed import clamp_speed, force_for_speed, limit_acceleration, saturate
from companion.law.types import Egos, LawOutput, LawState, Neighbours, RingTarget

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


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


@inline_kernel
def _usable(
    b: int,
    nbr_pos: FloatArray,
    nbr_vel: FloatArray,
    nbr_valid: BoolArray,
    ex: float,
    ey: float,
    reach: float,
) -> IntArray:
    """Step 1: slots of ego ``b``'s neighbours that are valid, finite and within ``reach``."""
    K = nbr_pos.shape[1]
    idx = np.empty(K, dtype=np.int64)
    m = 0
    for k in range(K):
        if not nbr_valid[b, k]:
            continue
        nx, ny = nbr_pos[b, k, 0], nbr_pos[b, k, 1]
        if not (_finite2(nx, ny) and _finite2(nbr_vel[b, k, 0], nbr_vel[b, k, 1])):
            continue
        if math.hypot(nx - ex, ny - ey) <= reach:
            idx[m] = k
            m += 1
    return idx[:m]


@inline_kernel
def _view(
    b: int,
    nbr_pos: FloatArray,
    nbr_id: IntArray,
    idx: IntArray,
    ex: float,
    ey: float,
    cx: float,
    cy: float,
) -> tuple[FloatArray, FloatArray, FloatArray, IntArray]:
    """The usable neighbours' offsets from the ego (M, 2), bearings and radii about the
    centre (M,), and ids (M,)."""
    m = idx.shape[0]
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
    return offsets, bearings, radii, ids


@inline_kernel
def _feed_forward(cvx: float, cvy: float, v_max: float) -> tuple[float, float]:
    """Step 3b: the force the speed law maps to the centre's velocity."""
    c_speed = math.hypot(cvx, cvy)
    if c_speed > 1e-12:
        f_ff = force_for_speed(c_speed, v_max)
        return cvx / c_speed * f_ff, cvy / c_speed * f_ff
    return 0.0, 0.0


@inline_kernel
def _topology(
    offsets: FloatArray,
    pred: int,
    succ: int,
    has_pred: bool,
    has_succ: bool,
    chord: float,
    k_t: float,
) -> tuple[float, float, float, float, float, float]:
    """Step 4: springs to the predecessor and successor, split into their attraction and
    repulsion sides, and the mean excess and spread of those two distances (NaN if none).
    Returns (ax, ay, rx, ry, excess, spread)."""
    ax = ay = rx = ry = 0.0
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
            rx += share * fx
            ry += share * fy
        d = math.hypot(offsets[j, 0], offsets[j, 1])
        d_sum += d
        d_sq += d * d
        d_count += 1
    excess = math.nan
    spread = math.nan
    if d_count > 0:
        mean = d_sum / d_count
        excess = mean - chord
        spread = math.sqrt(max(d_sq / d_count - mean * mean, 0.0))
    return ax, ay, rx, ry, excess, spread


@inline_kernel
def _command(
    fx: float,
    fy: float,
    evx: float,
    evy: float,
    offsets: FloatArray,
    idx: IntArray,
    ages: FloatArray,
    p: KernelParams,
    chord: float,
    speed_gain: float,
    dt: float,
) -> tuple[float, float, bool]:
    """Step 6: barrier added to the force (fx, fy), speed law, acceleration limit and
    separation guard. ``ages`` is the ego's row of neighbour ages (K,). Returns
    (vx, vy, guard acted)."""
    d_safe, a_max, v_max = p.safety_distance, p.a_max, p.v_max
    # The barrier guards close approaches; it never reaches the intended spacing, where it
    # would shift the equilibrium and, being stiff, make the ring oscillate.
    influence = max(d_safe, min(d_safe * p.repulsion_influence, 0.9 * chord))
    rep_gain = p.repulsion_gain
    if d_safe > 0.0:
        rep_gain = min(rep_gain, 0.5 * d_safe * d_safe / (speed_gain * influence))
    fsx, fsy = repulsion_force(offsets, idx, d_safe, influence, rep_gain)
    vx, vy = saturate(fx + fsx, fy + fsy, v_max)
    vx, vy = limit_acceleration(vx, vy, evx, evy, a_max, dt)
    vx, vy = clamp_speed(vx, vy, v_max)  # from an over-speed state the limit alone is not enough
    m = idx.shape[0]
    margins = np.empty(m)
    for j in range(m):
        margins[j] = d_safe + stale_margin(ages[idx[j]], a_max, v_max)
    return separation_guard(
        vx, vy, offsets, margins, a_max, dt, v_max, p.response_lag, p.report_age
    )


@inline_kernel
def _formed_test(
    ego_radius: float,
    radii: FloatArray,
    gaps: FloatArray,
    unheard: IntArray,
    excused: BoolArray,
    n: int,
    was_formed: bool,
    noise: FloatArray,
    p: KernelParams,
    dt: float,
    R: float,
) -> tuple[float, float, bool]:
    """Step 7: (own radius error, worst relative gap error in the view, formed) on a ring
    of radius ``R``; ``noise`` (the two errors' mean squares while formed) updated in place.

    Formed: both errors within their tolerances; unformed again only past
    ``formed_release`` × them. To count as formed again, a ring needs only to look as good
    as it did while formed: a real autopilot's tracking noise keeps the worst gap in a
    view above a tolerance set for a clean model most of the time, which would stall the
    transit on a good ring. The entry tolerance grows to ``formed_noise_margin`` × the
    measured RMS, never past half the release tolerance.

    ``excused`` (m + 1,) by sorted position (0: the ego; ``radii`` by neighbour index):
    members an obstacle deflects, left out as if unheard, their two gaps read as one (the
    ring passes the obstacle and re-forms, as the paper's does; a vehicle held off its slot
    by a margin must not hold the centre where its slot stays in that margin)."""
    m = radii.shape[0]
    radial = abs(ego_radius - R)
    view_radial = 0.0 if excused[0] else radial
    for j in range(m):
        view_radial = max(view_radial, abs(radii[j] - R))
    gap_err = math.nan
    if m > 0:
        g = TWO_PI / n
        worst = 0.0
        start = 0
        while start <= m and excused[start]:
            start += 1
        acc, count = 0.0, 0
        for i in range(m + 1 if start <= m else 0):
            q = (start + i) % (m + 1)
            acc += gaps[q]
            count += 1 + unheard[q]
            if not excused[(q + 1) % (m + 1)]:
                worst = max(worst, abs(acc / count - g))
                acc, count = 0.0, 0
        gap_err = worst / g
    r_tol = max(p.formed_radius_tol * R, p.formed_radius_floor)
    g_tol = p.formed_gap_tol
    if was_formed:
        r_tol, g_tol = r_tol * p.formed_release, g_tol * p.formed_release
    else:
        k, cap = p.formed_noise_margin, 0.5 * p.formed_release
        r_tol = min(max(r_tol, k * math.sqrt(noise[0])), cap * r_tol)
        g_tol = min(max(g_tol, k * math.sqrt(noise[1])), cap * g_tol)
    formed = math.isfinite(gap_err) and view_radial <= r_tol and gap_err <= g_tol
    if formed:
        w = min(dt / p.formed_noise_tau, 1.0)
        noise[0] += w * (view_radial * view_radial - noise[0])
        noise[1] += w * (gap_err * gap_err - noise[1])
    return radial, gap_err, formed


@kernel
def _ego_tick(b: int, inp: TickInputs, p: KernelParams, dt: float, out: TickOutputs) -> None:
    """One ego's tick (the module docstring's steps), written into row ``b`` of ``out``."""
    R, v_max = p.radius, p.v_max
    if inp.radius[b] > 0.0:  # NaN compares false: the parameters' radius
        R = inp.radius[b]
    ex, ey = inp.ego_pos[b, 0], inp.ego_pos[b, 1]
    cx, cy = inp.centre[b, 0], inp.centre[b, 1]
    out.alpha[b], out.beta[b] = inp.alpha[b], inp.beta[b]
    out.noise[b, 0], out.noise[b, 1] = inp.noise[b, 0], inp.noise[b, 1]
    out.velocity[b, 0] = out.velocity[b, 1] = 0.0
    out.slot[b, 0], out.slot[b, 1] = cx, cy
    out.radial_error[b] = out.gap_error[b] = math.nan
    out.n_used[b], out.pred_id[b], out.succ_id[b] = 0, -1, -1
    out.guard_active[b], out.formed[b] = False, False
    if not (_finite2(ex, ey) and _finite2(cx, cy)):
        return  # no trustworthy own state: command nothing
    evx, evy = inp.ego_vel[b, 0], inp.ego_vel[b, 1]
    if not _finite2(evx, evy):
        evx = evy = 0.0
    cvx, cvy = inp.centre_vel[b, 0], inp.centre_vel[b, 1]
    if not _finite2(cvx, cvy):
        cvx = cvy = 0.0

    # 1. Usable neighbours.
    reach = p.comm_range * (1.0 + p.range_tolerance)
    idx = _usable(b, inp.nbr_pos, inp.nbr_vel, inp.nbr_valid, ex, ey, reach)
    m = idx.shape[0]
    offsets, bearings, radii, ids = _view(b, inp.nbr_pos, inp.nbr_id, idx, ex, ey, cx, cy)

    # 2. Ring order and target spacing.
    ego_bearing = math.atan2(ey - cy, ex - cx)
    ego_radius = math.hypot(ex - cx, ey - cy)
    order, ccw = counter_clockwise_order(ego_bearing, inp.ego_id[b], bearings, ids)
    n = max(inp.n_live[b], m + 1)
    # Partial hearing only: unheard vehicles lie where the ring is out of reach.
    far = far_cosine(ego_radius, R, reach) if p.comm_range < 2.0 * R else 2.0
    rank, gaps, unheard, certain = ranks_with_unheard(order, ccw, n, far)
    chord = 2.0 * R * math.sin(math.pi / max(n, 2))

    # 3. Guidance to the slot, and feed-forward of the centre's motion. The neighbours'
    # slots are relayed only when some vehicles are unheard (a full view needs no relay).
    slots = np.full(m, math.nan)
    if unheard.sum() > 0:
        for j in range(m):
            slots[j] = inp.nbr_slot[b, idx[j]]
    slot_bearing = ring_rotation(
        ego_bearing, ego_radius, bearings, radii, slots, rank, certain, n, R
    )
    sx = cx + R * math.cos(slot_bearing)
    sy = cy + R * math.sin(slot_bearing)
    fgx, fgy = p.guidance_gain * (sx - ex), p.guidance_gain * (sy - ey)
    ffx, ffy = _feed_forward(cvx, cvy, v_max)

    # Sampled-data stability: the spring (its zigzag mode sees four times its gain) and the
    # barrier (steepest at the safety distance) are capped so each stays below half of the
    # per-step limit. At a 20 Hz loop the caps lie far above the defaults; at the paper's
    # 1 s iterations they bind.
    speed_gain = (2.0 / math.pi) * v_max * dt  # velocity step per unit force, per tick
    k_t = min(p.topology_gain, 0.5 / (4.0 * speed_gain))

    # 4. Springs to the angular predecessor and successor.
    has_succ = m > 0 and unheard[0] == 0
    has_pred = m > 0 and unheard[m] == 0
    succ = order[0] if m > 0 else -1
    pred = order[m - 1] if m > 0 else -1
    ax, ay, rx, ry, excess, spread = _topology(offsets, pred, succ, has_pred, has_succ, chord, k_t)

    # 5. Self-adaptive weights.
    th = p.threshold_fraction * chord
    release = p.hysteresis_release
    alpha = adaptive.alpha_next(inp.alpha[b], excess, th, th, release)
    beta = adaptive.beta_next(inp.beta[b], spread, excess, th, th, release)
    w_a, w_r = adaptive.alpha_weights(alpha)
    w_g, w_t = adaptive.beta_weights(beta)
    ftx = w_a * ax + w_r * rx
    fty = w_a * ay + w_r * ry

    # 6. Resultant, speed law, acceleration limit, separation guard.
    vx, vy, guarded = _command(
        ffx + w_g * fgx + w_t * ftx,
        ffy + w_g * fgy + w_t * fty,
        evx,
        evy,
        offsets,
        idx,
        inp.nbr_age[b],
        p,
        chord,
        speed_gain,
        dt,
    )

    # 7. Formed test over the one-hop view, with hysteresis, the excused left out.
    excused = np.empty(m + 1, dtype=np.bool_)
    excused[0] = inp.ego_excused[b]
    for q in range(m):
        excused[q + 1] = inp.nbr_excused[b, idx[order[q]]]
        if excused[q + 1]:
            radii[order[q]] = R  # out of the radius test
    radial, gap_err, formed = _formed_test(
        ego_radius, radii, gaps, unheard, excused, n, inp.formed[b], out.noise[b], p, dt, R
    )

    out.velocity[b, 0], out.velocity[b, 1] = vx, vy
    out.alpha[b], out.beta[b] = alpha, beta
    out.formed[b] = formed
    out.slot[b, 0], out.slot[b, 1] = sx, sy
    out.radial_error[b] = radial
    out.gap_error[b] = gap_err
    out.n_used[b] = m
    out.pred_id[b] = inp.nbr_id[b, idx[pred]] if has_pred else -1
    out.succ_id[b] = inp.nbr_id[b, idx[succ]] if has_succ else -1
    out.guard_active[b] = guarded


@inline_kernel
def _shapes_agree(inp: TickInputs, out: TickOutputs) -> bool:
    """Every input and output has the B rows (and the K neighbour slots, the 2 columns)
    the kernel indexes it by: compiled code does not check its indices, so a short array
    would be read past its end. A few comparisons per call, none per element."""
    B, K = inp.ego_pos.shape[0], inp.nbr_pos.shape[1]
    ok = inp.nbr_pos.shape[0] == B and inp.nbr_pos.shape[2] >= 2
    ok = ok and inp.nbr_vel.shape[0] == B and inp.nbr_vel.shape[1] == K
    ok = ok and inp.nbr_vel.shape[2] >= 2
    ok = ok and inp.nbr_id.shape[0] == B and inp.nbr_id.shape[1] == K
    for a in (inp.nbr_valid, inp.nbr_excused):
        ok = ok and a.shape[0] == B and a.shape[1] == K
    for f in (inp.nbr_age, inp.nbr_slot):
        ok = ok and f.shape[0] == B and f.shape[1] == K
    for v in (inp.ego_pos, inp.ego_vel, inp.centre, inp.centre_vel, inp.noise):
        ok = ok and v.shape[0] == B and v.shape[1] >= 2
    for i in (inp.ego_id, inp.n_live):
        ok = ok and i.shape[0] == B
    for m in (inp.alpha, inp.beta):
        ok = ok and m.shape[0] == B
    ok = ok and inp.ego_excused.shape[0] == B and inp.formed.shape[0] == B
    ok = ok and inp.radius.shape[0] == B
    for w in (out.velocity, out.noise, out.slot):
        ok = ok and w.shape[0] >= B and w.shape[1] >= 2
    ok = ok and out.alpha.shape[0] >= B and out.beta.shape[0] >= B
    ok = ok and out.formed.shape[0] >= B and out.guard_active.shape[0] >= B
    ok = ok and out.radial_error.shape[0] >= B and out.gap_error.shape[0] >= B
    ok = ok and out.n_used.shape[0] >= B and out.pred_id.shape[0] >= B
    return ok and out.succ_id.shape[0] >= B


@inline_kernel
def _ego_loop(inp: TickInputs, p: KernelParams, dt: float, out: TickOutputs) -> None:
    if not _shapes_agree(inp, out):
        raise ValueError("law inputs: arrays of different batch or neighbour counts")
    for b in range(inp.ego_pos.shape[0]):
        _ego_tick(b, inp, p, dt, out)


@kernel
def _batch_tick(
    inp: tuple[np.ndarray, ...], p: tuple[float, ...], dt: float, out: tuple[np.ndarray, ...]
) -> None:
    """The compiled entry: plain tuples in, named inside. Numba's dispatcher types a plain
    tuple from a cached fingerprint but a NamedTuple through its slow path (a few µs per
    call, a third of a one-vehicle tick), so the NamedTuples cross as plain tuples."""
    _ego_loop(TickInputs(*inp), KernelParams(*p), dt, TickOutputs(*out))


def distributed_step(
    egos: Egos,
    nbrs: Neighbours,
    target: RingTarget,
    state: LawState,
    params: DistributedParams,
    dt: float,
) -> LawOutput:
    """One control tick for every ego in the batch; see the module docstring."""
    out = tick_outputs(egos.pos.shape[0])
    _batch_tick(
        tick_inputs(egos, nbrs, target, state), cached_kernel_params(params), float(dt), out
    )
    return law_output(out)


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
