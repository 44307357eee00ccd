"""The distributed collective-motion law: each vehicle decides from what it has heard.

Per ego, one tick:

1. Neighbours: heard, fresh, finite and within the communication range Rc.
2. Ring order by bearing around the circle centre (:mod:`companion.law.ring`); target
   spacing from the number of live vehicles N: angle 2π/N, chord 2R·sin(π/N).
3. Guidance F_G toward the ego's own slot on the evenly spaced ring, the slot being where
   every heard vehicle's bearing and rank put it (the order-preserving assignment), plus a
   feed-forward of the centre's motion along the path.
4. Topology F_T: a spring to the angular predecessor and successor with its zero at the
   target chord (one action function, so the equilibrium is the intended spacing), its
   attraction and repulsion sides weighted by α_A/α_R.
5. Self-adaptive weights: α on the mean neighbour distance, β on their spread, each a
   Schmitt trigger (:mod:`companion.law.adaptive`) so they cannot chatter.
6. F = F_ff + β_G·F_G + β_T·F_T + F_S (barrier repulsion inside the influence distance),
   speed ``atan(|F|)·2/π·Vmax``, acceleration limited, then the separation guard.
7. Formed test from local information: the radius error of every vehicle in the ego's
   one-hop view and every angular gap between them, with hysteresis.

Pure: no I/O, no clock. Vectorised over a batch of egos (see :mod:`companion.law.types`).
"""

from __future__ import annotations

import numpy as np

from companion.law import adaptive
from companion.law.params import DistributedParams
from companion.law.ring import TWO_PI, RingView, ring_rotation, ring_view
from companion.law.separation import repulsion_force, separation_guard
from companion.law.speed import FloatArray, force_for_speed, limit_acceleration, saturate
from companion.law.types import Egos, LawOutput, LawState, Neighbours, RingTarget


def _finite_rows(a: FloatArray) -> np.ndarray:
    return np.asarray(np.isfinite(a).all(axis=-1))


def neighbour_springs(
    offsets: FloatArray, dist: FloatArray, view: RingView, chord: FloatArray, gain: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Spring forces toward the angular predecessor and successor, zero at ``chord``.

    Returns the attraction part (neighbours farther than the chord), the repulsion part
    (nearer), each summed over the two, and the two distances (B, 2), NaN where absent.
    With a single neighbour it is both predecessor and successor and counts once.
    """
    B = offsets.shape[0]
    rows = np.arange(B)
    attract = np.zeros((B, 2))
    repel = np.zeros((B, 2))
    dists = np.full((B, 2), np.nan)
    for col, (idx, has) in enumerate(((view.pred, view.has_pred), (view.succ, view.has_succ))):
        d = dist[rows, idx]
        u = offsets[rows, idx] / np.maximum(d, 1e-9)[:, None]
        stretch = gain * (d - chord)
        spring = np.where(has[:, None], u * stretch[:, None], 0.0)
        attract += np.where((stretch > 0)[:, None], spring, 0.0)
        repel += np.where((stretch < 0)[:, None], spring, 0.0)
        dists[:, col] = np.where(has, d, np.nan)
    same = view.has_pred & view.has_succ & (view.pred == view.succ)
    attract = np.where(same[:, None], attract / 2.0, attract)
    repel = np.where(same[:, None], repel / 2.0, repel)
    return attract, repel, dists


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
    rows = np.arange(B)
    ego_ok = _finite_rows(egos.pos) & _finite_rows(egos.vel) & _finite_rows(target.centre)
    ego_pos = np.where(ego_ok[:, None], egos.pos, 0.0)
    ego_vel = np.where(ego_ok[:, None] & _finite_rows(egos.vel)[:, None], egos.vel, 0.0)
    centre = np.where(ego_ok[:, None], target.centre, 0.0)
    centre_vel = np.where(_finite_rows(target.centre_vel)[:, None], target.centre_vel, 0.0)

    nbr_ok = _finite_rows(nbrs.pos) & _finite_rows(nbrs.vel)
    nbr_pos = np.where(nbr_ok[..., None], nbrs.pos, 0.0)
    offsets = nbr_pos - ego_pos[:, None, :]
    dist = np.hypot(offsets[..., 0], offsets[..., 1])
    valid = nbrs.valid & nbr_ok & (dist <= params.comm_range * (1.0 + params.range_tolerance))

    view = ring_view(
        ego_pos - centre, egos.ids, nbr_pos - centre[:, None, :], nbrs.ids, valid, target.n_live
    )
    n = np.maximum(target.n_live, view.n_view)
    R = params.radius

    # Guidance: straight to the ego's slot on the evenly spaced ring, plus feed-forward.
    slot_bearing = ring_rotation(view, valid, n, R)
    slot = centre + R * np.stack([np.cos(slot_bearing), np.sin(slot_bearing)], axis=1)
    force_g = params.guidance_gain * (slot - ego_pos)
    c_speed = np.hypot(centre_vel[:, 0], centre_vel[:, 1])
    ff_dir = centre_vel / np.maximum(c_speed, 1e-12)[:, None]
    force_ff = ff_dir * force_for_speed(c_speed, params.v_max)[:, None]

    # Topology: springs to the angular predecessor and successor, zero at the target chord.
    chord = 2.0 * R * np.sin(np.pi / np.maximum(n, 2))
    attract, repel, dists = neighbour_springs(offsets, dist, view, chord, params.topology_gain)

    # Self-adaptive weights on the mean and spread of the neighbour distances.
    have = np.isfinite(dists).any(axis=1)
    safe_dists = np.where(have[:, None], dists, 0.0)
    mean_excess = np.where(have, np.nanmean(safe_dists, axis=1) - chord, np.nan)
    spread = np.where(have, np.nanstd(safe_dists, axis=1), np.nan)
    th = params.threshold_fraction * chord
    release = params.hysteresis_release
    alpha = adaptive.alpha_mode(state.alpha, mean_excess, th, th, release)
    beta = adaptive.beta_mode(state.beta, spread, mean_excess, th, th, release)
    a_attr, a_rep = adaptive.weights(alpha, adaptive.ALPHA_WEIGHTS)
    b_g, b_t = adaptive.weights(beta, adaptive.BETA_WEIGHTS)
    force_t = a_attr[:, None] * attract + a_rep[:, None] * repel

    force_s = repulsion_force(
        offsets,
        valid,
        params.safety_distance,
        params.safety_distance * params.repulsion_influence,
        params.repulsion_gain,
    )
    force = force_ff + b_g[:, None] * force_g + b_t[:, None] * force_t + force_s
    velocity = saturate(force, params.v_max)
    velocity = limit_acceleration(velocity, ego_vel, params.a_max, dt)
    velocity, guarded = separation_guard(
        velocity, offsets, valid, params.safety_distance, params.a_max, dt, params.v_max
    )
    velocity = np.where(ego_ok[:, None], velocity, 0.0)

    # Formed test over the ego's one-hop view: every heard vehicle on the circle and every
    # gap between consecutive ones even, with hysteresis.
    radial_error = np.abs(view.ego_radius - R)
    view_radial = np.maximum(
        radial_error, np.where(valid, np.abs(view.radius - R), 0.0).max(axis=1, initial=0.0)
    )
    gap = TWO_PI / n
    gap_dev = np.where(view.gap_used, np.abs(view.gaps - gap[:, None]), 0.0)
    gap_err = np.where(view.gap_used.any(axis=1), gap_dev.max(axis=1) / gap, np.nan)
    tol_r = params.formed_radius_tol * R
    tol_g = params.formed_gap_tol
    rel = params.formed_release
    g = np.where(np.isfinite(gap_err), gap_err, np.inf)
    enter = ego_ok & (view_radial <= tol_r) & (g <= tol_g)
    stay = ego_ok & (view_radial <= tol_r * rel) & (g <= tol_g * rel)
    formed = np.where(state.formed, stay, enter)

    return LawOutput(
        velocity=velocity,
        state=LawState(alpha=alpha, beta=beta, formed=formed),
        slot=slot,
        radial_error=radial_error,
        gap_error=gap_err,
        n_used=valid.sum(axis=1).astype(np.int64),
        pred_id=np.where(view.has_pred, nbrs.ids[rows, view.pred], -1).astype(np.int64),
        succ_id=np.where(view.has_succ, nbrs.ids[rows, view.succ], -1).astype(np.int64),
        guard_active=guarded,
    )
