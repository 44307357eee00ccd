"""Leader mode (issue 15 §1) over many seeded starts: forming, transit, leader loss.

    python -m swarm_tools.bench.leader [--seeds 100] [--workers 2] [--only TEXT] [--out DIR]
        [--min-pace F]

The paper's case (config/formation_paper.yaml: R = 150 m, Rc = 300 m, 1 s steps) with
``guidance: leader`` (vehicle 0 leads, every vehicle may take over), N = 25 on the line and
the sine path and N = 50 on the line; the leader is removed 200 s in (in transit; up to
then each run is the intact one). Per run: time to form ÷ T*, transit gap CV while the ring
is whole and again once the ring of N − 1 has re-formed, and after the loss: the seconds
until the centre moves on at ≥ 90 % of the transit speed for 5 s (``resume_s``; the
vehicles' centroid along the path likewise, ``centroid_resume_s``), until the ring is
back within gap CV 0.05 for 5 s (``reformed_s``), the longest stretch any live
vehicle's centre stood still (``longest_stop_s``), how far the live vehicles' centroid
strayed from the path (÷ R, ``path_err_after_rel``) and who leads. ``--only`` runs the
columns whose "suite, mission" contains it; ``--min-pace`` sets ``mission.leader.min_pace``
(default: the config's, 0.5; it bounds how far a ring with a wide hole slows down).
Writes ``leader.json`` and ``leader.md`` to ``--out`` (default docs/benchmarks).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import numpy as np

from companion.mission.progress import Phase
from swarm_common.config import load_model
from swarm_tools.analysis.assignment import bottleneck_time
from swarm_tools.analysis.jsonio import jsonable
from swarm_tools.analysis.metrics import first_held, percentile_summary
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import Trajectory, run
from swarm_tools.formation_sim.evaluate import StepSeries, evaluate, step_series

BASE = Path(__file__).resolve().parents[2] / "config" / "formation_paper.yaml"
LOSS_AT = 200.0  # s: well into transit on both paths
HOLD = 5.0  # s a resumed speed or re-formed ring must hold


def suites() -> dict[str, dict[str, Any]]:
    """Name → swarm size and missions; every run loses its leader at ``LOSS_AT`` (before it,
    the run is the intact one: the same seed, the same start, the same messages)."""
    return {
        "leader N=25": {"n": 25, "missions": ("line", "sine")},
        "leader N=50": {"n": 50, "missions": ("line",)},
    }


def _config(
    n: int, loss: bool, mission: str, seed: int, min_pace: float | None = None
) -> FormationSimConfig:
    data = load_model(BASE, FormationSimConfig).model_dump()
    m = {**data["missions"][mission], "guidance": "leader"}
    if min_pace is not None:
        m["leader"] = {**m["leader"], "min_pace": min_pace}
    data.update(n=n, missions={mission: m}, seed=seed, seeds=1)
    data["removals"] = [{"vehicle": 0, "at": LOSS_AT}] if loss else []
    return FormationSimConfig.model_validate(data)


def loss_metrics(
    tr: Trajectory, loss_at: float, transit_speed: float, series: StepSeries
) -> dict[str, Any]:
    """Resume, re-form and stop times after the leader is removed at ``loss_at``."""
    k0 = round(loss_at / tr.dt)
    hold = max(1, round(HOLD / tr.dt))
    live = tr.alive[-1]
    s = np.median(tr.s[:, live], axis=1)
    arrived = np.flatnonzero(s >= tr.path.length - 1e-3)
    end = int(arrived[0]) if arrived.size else len(s)
    speed = np.diff(s) / tr.dt
    moving = speed[k0:end] >= 0.9 * transit_speed
    resumed = first_held(moving, min(hold, max(1, moving.size)))
    # The same test on what the vehicles do: their centroid's velocity along the path.
    centroid = tr.pos[:, live].mean(axis=1)
    along = np.einsum("kd,kd->k", np.diff(centroid, axis=0) / tr.dt, tr.path.tangent(s[:-1]))
    flying = along[k0:end] >= 0.9 * transit_speed
    flown = first_held(flying, min(hold, max(1, flying.size)))
    reformed = first_held(series.gap_cv[k0:end] <= 0.05, hold)
    still = np.diff(tr.s[k0:end][:, live], axis=0) <= 1e-9
    longest = 0
    for col in still.T:
        run_ = 0
        for st in col:
            run_ = run_ + 1 if st else 0
            longest = max(longest, run_)
    leaders = set(tr.leader[-1][live].tolist()) if tr.leader is not None else set()
    off = series.path_err[k0:end]
    return {
        "path_err_after_rel": float(np.nanmax(off)) / tr.radius if off.size else math.nan,
        "resume_s": math.nan if resumed is None else resumed * tr.dt,
        "centroid_resume_s": math.nan if flown is None else flown * tr.dt,
        "reformed_s": math.nan if reformed is None else reformed * tr.dt,
        "longest_stop_s": longest * tr.dt,
        "one_new_leader": len(leaders) == 1 and 0 not in leaders,
        "new_leader": min(leaders) if leaders else -1,
    }


def _one(args: tuple[int, str, int, float | None]) -> dict[str, Any]:
    n, mission, seed, min_pace = args
    loss = True
    cfg = _config(n, loss, mission, seed, min_pace)
    tr = run(cfg, mission, cfg.missions[mission], seed)
    tstar = bottleneck_time(tr.pos[0], tr.path.waypoints[0], tr.radius, tr.v_max)
    series = step_series(tr)
    out = evaluate(tr, cfg.thresholds, tstar, series)
    out.pop("waypoint_times_s", None)
    if loss:
        # Transit shape while the ring is whole: from formed to the loss.
        k0 = round(LOSS_AT / tr.dt)
        formed = out["time_to_form_s"]
        k1 = round(formed / tr.dt) if math.isfinite(formed) else k0
        transit = (tr.phase[k1:k0] == Phase.TRANSIT).any(axis=1)
        cv = series.gap_cv[k1:k0][transit]
        out["transit_gap_cv_max"] = float(np.nanmax(cv)) if cv.size else math.nan
        out.update(loss_metrics(tr, LOSS_AT, cfg.missions[mission].transit_speed, series))
        # And once the ring of N − 1 has re-formed, to the end of the path.
        if math.isfinite(out["reformed_s"]):
            k2 = k0 + round(out["reformed_s"] / tr.dt)
            transit = (tr.phase[k2:] == Phase.TRANSIT).any(axis=1)
            cv = series.gap_cv[k2:][transit]
            out["transit_gap_cv_after_max"] = float(np.nanmax(cv)) if cv.size else math.nan
        else:
            out["transit_gap_cv_after_max"] = math.nan
    out["seed"] = seed
    return out


KEYS = (
    "form_ratio", "transit_gap_cv_max", "transit_gap_cv_after_max", "min_separation_m",
    "resume_s", "centroid_resume_s", "reformed_s", "longest_stop_s", "path_err_after_rel",
)  # fmt: skip
FLAGS = ("formed", "arrived", "one_new_leader")


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"runs": len(runs)}
    for key in KEYS:
        values = [float(r[key]) for r in runs if key in r]
        if values:
            out[key] = percentile_summary(values, key == "min_separation_m")
            out[key]["nan"] = int(sum(math.isnan(v) for v in values))
    for key in FLAGS:
        if key in runs[0]:
            out[f"{key}_fraction"] = float(np.mean([bool(r[key]) for r in runs]))
    out["within_2_tstar_fraction"] = float(np.mean([r["form_ratio"] <= 2.0 for r in runs]))
    out["transit_cv_ok_fraction"] = float(np.mean([r["transit_gap_cv_max"] <= 0.05 for r in runs]))
    if "resume_s" in runs[0]:
        out["resume_within_10s_fraction"] = float(np.mean([r["resume_s"] <= 10.0 for r in runs]))
    return out


def markdown(results: dict[str, Any], command: str) -> str:
    cols = [(s, m) for s, r in results.items() for m in r]
    rows = [
        ("formed within 2 × T* (fraction)", "within_2_tstar_fraction", None),
        ("time to form ÷ T*, median / worst", "form_ratio", "mw"),
        ("transit gap CV max (ring whole), median / worst", "transit_gap_cv_max", "mw"),
        ("transit gap CV ≤ 0.05 (fraction)", "transit_cv_ok_fraction", None),
        ("transit gap CV max after re-forming, median / worst", "transit_gap_cv_after_max", "mw"),
        ("min separation (m), worst", "min_separation_m", "worst"),
        ("arrived (fraction)", "arrived_fraction", None),
        ("resumed within 10 s of the loss (fraction)", "resume_within_10s_fraction", None),
        ("resume after loss (s), median / worst", "resume_s", "mw"),
        ("vehicles' centroid resumed (s), median / worst", "centroid_resume_s", "mw"),
        ("ring re-formed, gap CV ≤ 0.05 (s), median / worst", "reformed_s", "mw"),
        ("longest stop of any centre (s), worst", "longest_stop_s", "worst"),
        ("centroid off the path after the loss ÷ R, median / worst", "path_err_after_rel", "mw"),
        ("one new leader, agreed (fraction)", "one_new_leader_fraction", None),
    ]
    lines = [
        "# Leader mode",
        "",
        f"Produced by `{command}`. Targets (issue 15): form within 2 × T*, transit gap CV",
        "≤ 0.05, resume within 10 s after the leader is lost.",
        "",
        "| metric | " + " | ".join(f"{s}, {m}" for s, m in cols) + " |",
        "|" + "---|" * (len(cols) + 1),
    ]
    for label, key, stat in rows:
        cells = []
        for s, m in cols:
            v = results[s][m].get(key)
            field = "median" if stat in (None, "mw") else stat
            if v is None or (isinstance(v, dict) and v.get(field) is None):
                cells.append("—")
            elif stat == "mw":
                cells.append(f"{v['median']:.3g} / {v['worst']:.3g}")
            elif stat is not None:
                cells.append(f"{v[stat]:.3g}")
            else:
                cells.append(f"{v:.3g}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _write(results: dict[str, Any], out: Path, seeds: int, min_pace: float | None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "leader.json").write_text(json.dumps(jsonable(results), indent=1))
    command = f"python -m swarm_tools.bench.leader --seeds {seeds}"
    if min_pace is not None:
        command += f" --min-pace {min_pace:g}"
    (out / "leader.md").write_text(markdown(results, command))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks"))
    ap.add_argument("--min-pace", type=float, help="mission.leader.min_pace (default: config)")
    ap.add_argument("--only", help='run only the columns whose "suite, mission" contains this')
    args = ap.parse_args()
    results: dict[str, Any] = {}
    ctx = mp.get_context("spawn")
    started = time.perf_counter()
    with ctx.Pool(args.workers) as pool:
        for name, suite in suites().items():
            for mission in suite["missions"]:
                if args.only and args.only not in f"{name}, {mission}":
                    continue
                results.setdefault(name, {})
                jobs = [(suite["n"], mission, s, args.min_pace) for s in range(args.seeds)]
                runs = pool.map(_one, jobs, chunksize=max(1, args.seeds // (4 * args.workers)))
                results[name][mission] = summarise(runs)
                print(f"{name}, {mission}: {json.dumps(jsonable(results[name][mission]))}")
                # After every column: partial runs count.
                _write(results, args.out, args.seeds, args.min_pace)
    print(f"wrote {args.out / 'leader.md'} in {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
