"""What a bed flight's recording shows: separation throughout, agreement after a heal, and
after a router's host is lost, how long the swarm was split and when all were heard again.

Agreement: every live vehicle's progress ``s`` within ``progress_tol`` m of the others and
the ring's gap CV at most ``gap_cv_tol``, held for ``hold`` s. Its time is counted from the
heal (NaN: never reached before the recording ended).
"""

from __future__ import annotations

import math
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from swarm_tools.analysis.metrics import first_held
from swarm_tools.fleet.recording import load
from swarm_tools.fleet.report import trajectory
from swarm_tools.formation_sim.evaluate import step_series


def progress_spread(s: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """Per step: the largest minus the smallest progress of the live vehicles (m)."""
    out = np.full(len(s), np.nan)
    for k in range(len(s)):
        if alive[k].sum() >= 2:
            out[k] = float(s[k][alive[k]].max() - s[k][alive[k]].min())
    return out


def agreement_after(
    t: np.ndarray, spread: np.ndarray, gap_cv: np.ndarray, since: float,
    progress_tol: float = 1.0, gap_cv_tol: float = 0.05, hold: float = 2.0,
) -> float:  # fmt: skip
    """Seconds from ``since`` until agreement holds for ``hold`` s (NaN: never)."""
    after = t >= since
    if not after.any():
        return math.nan
    ok = (spread <= progress_tol) & (gap_cv <= gap_cv_tol)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.1
    idx = first_held(ok[after], max(1, round(hold / dt)))
    return math.nan if idx is None else float(t[after][idx] - since)


def split_after(
    t: np.ndarray, alive: np.ndarray, since: float, hold: float = 2.0
) -> tuple[float, float]:
    """After ``since``: the s in which some vehicle was not heard (the recording's view, a
    vehicle counts as gone after ``report.STALE_S`` s of silence), and the s until every
    vehicle was heard again and stayed so for ``hold`` s (NaN: never)."""
    after = t >= since
    if not after.any():
        return math.nan, math.nan
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.1
    everyone = np.asarray(np.asarray(alive)[after].all(axis=1), dtype=bool)
    split = float((~everyone).sum() * dt)
    gone = np.flatnonzero(~everyone)
    start = int(gone[0]) if len(gone) else 0  # the split's first step
    idx = first_held(everyone[start:], max(1, round(hold / dt)))
    back = math.nan if idx is None else float(t[after][start + idx] - since)
    return split, back


def analyse(recording: FsPath, events: dict[str, float]) -> dict[str, Any]:
    """Separation and agreement figures of one flight (``events``: recording-clock s)."""
    rec = load(recording)
    tr, t0 = trajectory(rec)
    series = step_series(tr)
    t = tr.time + t0
    spread = progress_spread(tr.s, tr.alive)
    out: dict[str, Any] = {
        "min_separation_m": float(np.nanmin(series.min_sep)),
        "safety_distance_m": float(tr.safety_distance),
    }
    if "partition" in events and "heal" in events:
        cut = (t >= events["partition"]) & (t < events["heal"])
        out["min_separation_partition_m"] = float(np.nanmin(series.min_sep[cut]))
        out["progress_spread_partition_max_m"] = float(np.nanmax(spread[cut]))
        out["agreement_after_heal_s"] = agreement_after(t, spread, series.gap_cv, events["heal"])
    if "router_lost" in events:
        lost = events["router_lost"]
        split, back = split_after(t, tr.alive, lost)
        after = t >= lost
        out["split_s"], out["reconnect_s"] = split, back
        out["min_separation_after_loss_m"] = float(np.nanmin(series.min_sep[after]))
        out["progress_spread_after_loss_max_m"] = float(np.nanmax(spread[after]))
        out["agreement_after_loss_s"] = agreement_after(t, spread, series.gap_cv, lost)
    return out
