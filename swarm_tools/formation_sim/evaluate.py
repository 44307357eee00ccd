"""Metrics of one recorded run, and their aggregate over seeds.

Every key carries its unit: ``_s`` seconds, ``_m`` metres, ``_rel`` a fraction of R,
``_ratio`` dimensionless, ``_steps`` a count of simulation steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.mission.progress import Phase
from swarm_tools.analysis.metrics import (
    algebraic_connectivity,
    first_held,
    ideal_chord,
    longest_run,
    order_parameter,
    percentile_summary,
    snapshot,
)
from swarm_tools.formation_sim.config import Thresholds
from swarm_tools.formation_sim.engine import Trajectory


@dataclass(frozen=True)
class StepSeries:
    """Shape of the ring at every step (NaN where fewer than two vehicles are alive)."""

    gap_cv: np.ndarray
    radius_rel: np.ndarray  # radius RMS ÷ R
    min_sep: np.ndarray  # m
    path_err: np.ndarray  # m, centroid to path
    chord: np.ndarray  # m, ideal chord for the live count


def step_series(tr: Trajectory) -> StepSeries:
    """The per-step shape metrics, computed once for both the evaluation and the plots."""
    T = len(tr.time)
    s = StepSeries(*(np.full(T, np.nan) for _ in range(5)))
    radius = planned_radius(tr)
    for k in range(T):
        alive = tr.alive[k]
        if alive.sum() < 2:
            continue
        snap = snapshot(tr.pos[k][alive], tr.ref_centre[k], float(radius[k]))
        s.gap_cv[k], s.radius_rel[k] = snap.gap_cv, snap.radius_rms_rel
        s.min_sep[k] = snap.min_separation_m
        s.path_err[k] = float(tr.path.distance_to(tr.pos[k][alive].mean(axis=0)))
        s.chord[k] = ideal_chord(float(radius[k]), int(alive.sum()))
    return s


def planned_radius(tr: Trajectory) -> np.ndarray:
    """The ring radius the swarm aims for at each step (T,): R, or the obstacle plan's at
    the live vehicles' median progress."""
    if tr.obstacles is None:
        return np.full(len(tr.time), tr.radius)
    s = np.where(tr.alive, tr.s, np.nan)
    any_alive = np.asarray(tr.alive.any(axis=1))
    median = np.nanmedian(np.where(any_alive[:, None], s, 0.0), axis=1)
    return tr.obstacles.radius.at(median)


def obstacle_metrics(tr: Trajectory) -> dict[str, Any]:
    """Margin violations (vehicle-steps inside any margin), the least clearance, and the
    steps whose communication graph is partitioned (λ2 = 0, every step)."""
    assert tr.obstacles is not None
    omap = tr.obstacles.map
    clear = np.array(
        [omap.clearance(tr.pos[k][tr.alive[k]]).min(initial=np.inf) for k in range(len(tr.time))]
    )
    lam = np.array(
        [algebraic_connectivity(tr.pos[k][tr.alive[k]], tr.comm_range) for k in range(len(tr.time))]
    )
    return {
        "obstacle_violation_steps": int((clear < -1e-6).sum()),
        "obstacle_clearance_min_m": float(clear.min()),
        "partitioned_steps": int((lam <= 1e-9).sum()),
        "ring_radius_min_m": float(planned_radius(tr).min()),
    }


def evaluate(tr: Trajectory, th: Thresholds, tstar_s: float, series: StepSeries) -> dict[str, Any]:
    """All metrics of one run (see the module docstring for units)."""
    T = len(tr.time)
    R = tr.radius
    gap_cv, radius_rel, min_sep = series.gap_cv, series.radius_rel, series.min_sep
    path_err, chord = series.path_err, series.chord

    dwell = max(1, round(th.dwell / tr.dt))
    ok = (gap_cv <= th.formed_gap_cv) & (radius_rel <= th.formed_radius_rms)
    formed_idx = first_held(ok, dwell)
    out: dict[str, Any] = {
        "formed": formed_idx is not None,
        "tstar_s": tstar_s,
        "time_to_form_s": formed_idx * tr.dt if formed_idx is not None else math.nan,
        "steps_simulated": T,
        "min_separation_m": float(np.nanmin(min_sep)),
        "safety_violation_steps": int(np.nansum(min_sep < tr.safety_distance - 1e-9)),
        "guard_vehicle_ticks": tr.guard_steps,
    }
    out["form_ratio"] = out["time_to_form_s"] / tstar_s if tstar_s > 0 else math.nan
    if tr.mode == "distributed":  # what publish_every saves
        vehicle_s = float(tr.alive.sum()) * tr.dt
        out["states_per_vehicle_s"] = tr.states_sent / vehicle_s if vehicle_s > 0 else math.nan
    if tr.mode == "paper":  # the appendix's own convergence test, at the first path point
        conv = tr.appendix_converged_s
        out["appendix_converged_s"] = math.nan if conv is None else conv
        out["appendix_converged"] = conv is not None

    alive_phase = np.where(tr.alive, tr.phase, Phase.ARRIVED)
    in_transit = (tr.phase == Phase.TRANSIT).any(axis=1)
    arrived = (alive_phase == Phase.ARRIVED).all(axis=1)
    arrival = int(np.argmax(arrived)) if arrived.any() else None
    out["arrived"] = arrival is not None
    out["arrival_time_s"] = arrival * tr.dt if arrival is not None else math.nan
    if formed_idx is not None:
        after = slice(formed_idx, None)
        out["min_separation_formed_ratio"] = float(np.nanmin(min_sep[after] / chord[after]))
        out["lambda2_formed"] = algebraic_connectivity(
            tr.pos[formed_idx][tr.alive[formed_idx]], tr.comm_range
        )
    else:
        out["min_separation_formed_ratio"] = math.nan
        out["lambda2_formed"] = math.nan
    sample = range(0, T, max(1, round(1.0 / tr.dt)))
    out["lambda2_min"] = min(
        algebraic_connectivity(tr.pos[k][tr.alive[k]], tr.comm_range) for k in sample
    )

    transit = in_transit & ~arrived
    if formed_idx is not None:
        transit &= np.arange(T) >= formed_idx
    if transit.any():
        out["transit_gap_cv_max"] = float(np.nanmax(gap_cv[transit]))
        out["transit_gap_cv_p95"] = float(np.nanpercentile(gap_cv[transit], 95))
        out["transit_radius_rms_max_rel"] = float(np.nanmax(radius_rel[transit]))
        out["transit_centroid_path_error_max_m"] = float(np.nanmax(path_err[transit]))
        out["transit_centroid_path_error_rms_m"] = float(
            np.sqrt(np.nanmean(path_err[transit] ** 2))
        )
        out["transit_order_mean"] = float(
            np.mean([order_parameter(tr.vel[k][tr.alive[k]]) for k in np.flatnonzero(transit)])
        )
    else:
        for key in (
            "transit_gap_cv_max",
            "transit_gap_cv_p95",
            "transit_radius_rms_max_rel",
            "transit_centroid_path_error_max_m",
            "transit_centroid_path_error_rms_m",
            "transit_order_mean",
        ):
            out[key] = math.nan
    out["transit_centroid_path_error_max_rel"] = out["transit_centroid_path_error_max_m"] / R
    stalled = transit & _stalled(tr)
    good_ring = gap_cv <= th.transit_gap_cv
    out["transit_stall_max_s"] = longest_run(stalled) * tr.dt
    out["transit_stall_good_ring_max_s"] = longest_run(stalled & good_ring) * tr.dt
    out["transit_ok"] = bool(
        transit.any()
        and out["transit_gap_cv_max"] <= th.transit_gap_cv
        and out["transit_centroid_path_error_max_rel"] <= th.transit_centroid
    )
    out["final_gap_cv"] = float(gap_cv[-1])
    out["final_radius_rms_rel"] = float(radius_rel[-1])
    waypoint = waypoint_times(tr)
    out["waypoint_times_s"] = waypoint
    steps = np.diff([0.0, *[w for w in waypoint if math.isfinite(w)]])
    out["time_per_waypoint_median_s"] = float(np.median(steps[1:])) if steps.size > 1 else math.nan
    out["time_per_waypoint_max_s"] = float(np.max(steps[1:])) if steps.size > 1 else math.nan
    if tr.obstacles is not None:
        out.update(obstacle_metrics(tr))
    if tr.sensed_seen is not None and tr.sensed_seen.size:
        # When the last vehicle came to know the last sensed obstacle (inf: one never did).
        out["sensed_all_known_s"] = float(tr.sensed_seen.max())
    out["meets_targets"] = bool(
        out["formed"]
        and out["form_ratio"] <= 3.0
        and out["safety_violation_steps"] == 0
        and out["min_separation_formed_ratio"] >= th.formed_min_separation
    )
    return out


STALL_SPEED = 0.1  # m/s: progress slower than this, over a second, is a stall
STALL_WINDOW_S = 1.0


def _progress(tr: Trajectory) -> np.ndarray:
    """Per step: the swarm's progress, the median arc length of the live vehicles (m)."""
    s = np.where(tr.alive, tr.s, np.nan)
    any_alive = np.asarray(tr.alive.any(axis=1))
    return np.asarray(np.nanmedian(np.where(any_alive[:, None], s, 0.0), axis=1))


def _stalled(tr: Trajectory) -> np.ndarray:
    """Per step: the swarm's progress moves on slower than :data:`STALL_SPEED` over the
    :data:`STALL_WINDOW_S` that follows."""
    progress = _progress(tr)
    w = max(1, round(STALL_WINDOW_S / tr.dt))
    ahead = np.concatenate([progress[w:], np.full(w, np.inf)])  # the end is not a stall
    return np.asarray(ahead - progress < STALL_SPEED * w * tr.dt)


def waypoint_times(tr: Trajectory) -> list[float]:
    """Seconds at which the swarm (median progress of live vehicles) reached each waypoint."""
    progress = _progress(tr)
    times = []
    for length in tr.path.cumulative:
        hit = np.flatnonzero(progress >= length - 1e-6)
        times.append(float(hit[0] * tr.dt) if hit.size else math.nan)
    return times


_SKIP = {"waypoint_times_s"}
_HIGHER_IS_BETTER = {
    "min_separation_m",
    "min_separation_formed_ratio",
    "lambda2_min",
    "lambda2_formed",
    "transit_order_mean",
}


def aggregate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Median, p95 and worst of every numeric metric; the fraction true of every flag."""
    out: dict[str, Any] = {"runs": len(runs)}
    for key in runs[0]:
        if key in _SKIP:
            continue
        values = [r[key] for r in runs]
        if all(isinstance(v, bool) for v in values):
            out[f"{key}_fraction"] = float(np.mean(values))
        else:
            out[key] = percentile_summary([float(v) for v in values], key in _HIGHER_IS_BETTER)
    return out
