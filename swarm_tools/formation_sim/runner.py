"""``swarm formation``: run the configured missions over seeds, write metrics and plots."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path as FsPath
from typing import Any

from swarm_tools.analysis.assignment import bottleneck_time
from swarm_tools.analysis.jsonio import jsonable
from swarm_tools.formation_sim import plots
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import run
from swarm_tools.formation_sim.evaluate import aggregate, evaluate, step_series


def run_experiment(
    cfg: FormationSimConfig, out: FsPath | None, plot: bool = True, log: bool = True
) -> dict[str, Any]:
    """Every mission × seed; returns (and writes to ``out/metrics.json``) the metrics."""
    result: dict[str, Any] = {
        "mode": cfg.mode,
        "n": cfg.n,
        "dt_s": cfg.dt,
        "radius_m": cfg.radius,
        "v_max_mps": cfg.v_max,
        "seeds": list(range(cfg.seed, cfg.seed + cfg.seeds)),
        "missions": {},
    }
    waypoint_times: dict[str, list[float]] = {}
    for name, mission in cfg.missions.items():
        runs = []
        started = time.perf_counter()
        for seed in range(cfg.seed, cfg.seed + cfg.seeds):
            tr = run(cfg, name, mission, seed)
            tstar = bottleneck_time(tr.pos[0], tr.path.waypoints[0], tr.radius, tr.v_max)
            series = step_series(tr)
            metrics = evaluate(tr, cfg.thresholds, tstar, series)
            metrics["seed"] = seed
            runs.append(metrics)
            if plot and out is not None and seed == cfg.seed:
                if name == next(iter(cfg.missions)):
                    plots.formation_figure(tr, metrics["time_to_form_s"], out)
                plots.trajectories_figure(tr, out)
                plots.shape_figure(tr, series.gap_cv, series.radius_rel, out, cfg.thresholds)
                waypoint_times[name] = metrics["waypoint_times_s"]
            if log:
                _progress(name, seed, metrics)
        summary = aggregate(runs)
        summary["wall_time_s"] = time.perf_counter() - started
        result["missions"][name] = {"aggregate": summary, "runs": runs}
        if plot and out is not None and cfg.seeds > 1:
            plots.ratio_histogram([r["form_ratio"] for r in runs], cfg.mode, out / name)
    if plot and out is not None and waypoint_times:
        plots.waypoint_figure(waypoint_times, cfg.mode, out)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(jsonable(result), indent=2))
    return result


def _progress(name: str, seed: int, m: dict[str, Any]) -> None:
    form = m["time_to_form_s"]
    form_txt = f"{form:.0f} s ({m['form_ratio']:.2f} T*)" if math.isfinite(form) else "not formed"
    arrive = m["arrival_time_s"]
    arrive_txt = f"arrived {arrive:.0f} s" if math.isfinite(arrive) else "not arrived"
    print(
        f"[{name} seed {seed}] formed {form_txt}, {arrive_txt}, "
        f"transit gap CV max {m['transit_gap_cv_max']:.3f}, "
        f"min separation {m['min_separation_m']:.1f} m",
        flush=True,
    )
