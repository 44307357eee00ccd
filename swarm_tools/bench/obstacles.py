"""Obstacle scenarios over many seeded starts (issue 15 §2), each against its free path.

    python -m swarm_tools.bench.obstacles [--seeds 100] [--n 25 50] [--workers 2] [--out DIR]
        [--variant mapped|sensed] [--until HH:MM]

Every mission of ``config/formation_obstacles.yaml`` (``--variant sensed``:
``config/formation_obstacles_sensed.yaml``, the same obstacles off the map) runs at each N
over the same seeds twice: with its obstacles and without them (A/B in one run), so the
extra time is paired per seed. Hard requirements counted per run: vehicle-steps inside a
margin, steps with a partitioned communication graph (λ2 = 0, every step) and steps below
the safety distance.
Writes ``obstacles.json`` and ``obstacles.md`` (sensed: ``obstacles_sensed.*``) to ``--out``
(default docs/benchmarks). ``--until`` (UTC): each N keeps the seeds finished by then
(``runs`` says how many; later N get none).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm_common.config import load_model
from swarm_tools.analysis.jsonio import jsonable
from swarm_tools.bench.until import deadline_at, map_until
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.runner import run_experiment

CONFIGS = Path(__file__).resolve().parents[2] / "config"
BASE = CONFIGS / "formation_obstacles.yaml"
VARIANTS = {"mapped": BASE, "sensed": CONFIGS / "formation_obstacles_sensed.yaml"}


def _chunk(args: tuple[dict[str, Any], int, int]) -> dict[str, list[dict[str, Any]]]:
    data, first, count = args
    cfg = FormationSimConfig.model_validate({**data, "seed": first, "seeds": count})
    free = {f"{k}-free": {**m, "obstacles": []} for k, m in _free_of(data).items()}
    both = cfg.model_copy(
        update={"missions": {**cfg.missions, **FormationSimConfig(missions=free).missions}}
    )
    result = run_experiment(both, None, plot=False, log=False)
    return {name: m["runs"] for name, m in result["missions"].items()}


def _free_of(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """One obstacle-free twin per distinct path (missions on one path share it)."""
    out: dict[str, dict[str, Any]] = {}
    for name, m in data["missions"].items():
        out.setdefault(json.dumps(m["path"], sort_keys=True), {**m, "name": name})
    return {m.pop("name"): m for m in out.values()}


def _twin(data: dict[str, Any], name: str) -> str:
    path = json.dumps(data["missions"][name]["path"], sort_keys=True)
    twins = {json.dumps(m["path"], sort_keys=True): k for k, m in _free_of(data).items()}
    return f"{twins[path]}-free"


def run_n(
    n: int, seeds: int, workers: int, base: Path = BASE, deadline: float | None = None
) -> dict[str, Any]:
    """Every mission at ``n`` vehicles, with and without its obstacles, paired by seed
    (``deadline``: the leading seeds finished by then, ``time.time()`` seconds)."""
    data = {**load_model(base, FormationSimConfig).model_dump(), "n": n}
    per = max(1, seeds // (workers * (4 if deadline is None else 12)))
    jobs = [(data, s, min(per, seeds - s)) for s in range(0, seeds, per)]
    started = time.perf_counter()
    parts = map_until(_chunk, jobs, workers, deadline)
    runs: dict[str, list[dict[str, Any]]] = {}
    for part in parts:
        for name, rs in part.items():
            runs.setdefault(name, []).extend(rs)
    out: dict[str, Any] = {"wall_time_s": time.perf_counter() - started}
    if not parts:
        return out
    for name in data["missions"]:
        out[name] = summary(runs[name], runs[_twin(data, name)])
    return out


def summary(obst: list[dict[str, Any]], free: list[dict[str, Any]]) -> dict[str, Any]:
    """Hard-requirement counts, and the paired extra time to arrive."""
    extra = [
        a["arrival_time_s"] - b["arrival_time_s"]
        for a, b in zip(obst, free, strict=True)
        if math.isfinite(a["arrival_time_s"]) and math.isfinite(b["arrival_time_s"])
    ]
    base = [b["arrival_time_s"] for b in free if math.isfinite(b["arrival_time_s"])]
    return {
        "runs": len(obst),
        "arrived": sum(bool(r["arrived"]) for r in obst),
        "formed": sum(bool(r["formed"]) for r in obst),
        "margin_violation_runs": sum(r["obstacle_violation_steps"] > 0 for r in obst),
        "margin_violation_steps": sum(r["obstacle_violation_steps"] for r in obst),
        "partitioned_steps": sum(r["partitioned_steps"] for r in obst),
        "separation_violation_steps": sum(r["safety_violation_steps"] for r in obst),
        "clearance_min_m": min(r["obstacle_clearance_min_m"] for r in obst),
        "min_separation_m": min(r["min_separation_m"] for r in obst),
        "ring_radius_min_m": min(r["ring_radius_min_m"] for r in obst),
        "free_arrival_median_s": float(np.median(base)) if base else math.nan,
        "extra_time_median_s": float(np.median(extra)) if extra else math.nan,
        "extra_time_p95_s": float(np.percentile(extra, 95)) if extra else math.nan,
        "extra_time_max_s": float(np.max(extra)) if extra else math.nan,
        "transit_gap_cv_max_median": float(np.median([r["transit_gap_cv_max"] for r in obst])),
        **_known(obst),
    }


def _known(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Sensed obstacles only: when every vehicle knew every one (median, max over runs)."""
    known = [r["sensed_all_known_s"] for r in runs if "sensed_all_known_s" in r]
    if not known:
        return {}
    return {"all_known_median_s": float(np.median(known)), "all_known_max_s": max(known)}


def markdown(result: dict[str, Any], command: str, title: str = "") -> str:
    cols = [
        ("runs", "runs"), ("arrived", "arrived"), ("margin_violation_steps", "margin viol."),
        ("partitioned_steps", "partitioned"), ("separation_violation_steps", "sep. viol."),
        ("clearance_min_m", "min clearance m"), ("min_separation_m", "min sep. m"),
        ("ring_radius_min_m", "min R m"), ("free_arrival_median_s", "free arrival s"),
        ("extra_time_median_s", "extra median s"), ("extra_time_max_s", "extra max s"),
        ("transit_gap_cv_max_median", "gap CV max (median)"),
    ]  # fmt: skip
    lines = [
        f"# Obstacle scenarios (issue 15 §2){title}", "", f"Command: `{command}`", "",
        "| N | mission | " + " | ".join(c[1] for c in cols) + " |",
        "|---|---|" + "---|" * len(cols),
    ]  # fmt: skip
    if any("all_known_median_s" in s for per in result["by_n"].values() for s in per.values()
           if isinstance(s, dict)):  # fmt: skip
        cols += [("all_known_median_s", "all known s (median)"), ("all_known_max_s", "max")]
        lines[4] = "| N | mission | " + " | ".join(c[1] for c in cols) + " |"
        lines[5] = "|---|---|" + "---|" * len(cols)
    for n, per in result["by_n"].items():
        for name, s in per.items():
            if name == "wall_time_s":
                continue
            cells = [f"{s[k]:.2f}" if isinstance(s[k], float) else str(s[k]) for k, _ in cols]
            lines.append(f"| {n} | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--n", type=int, nargs="+", default=[25, 50])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("docs/benchmarks"))
    p.add_argument("--variant", choices=sorted(VARIANTS), default="mapped")
    p.add_argument("--until", help="HH:MM UTC: keep the seeds finished by then")
    args = p.parse_args(argv)
    deadline = deadline_at(args.until)
    result = {"seeds": args.seeds, "variant": args.variant, "by_n": {}}
    for n in args.n:
        per_n = run_n(n, args.seeds, args.workers, VARIANTS[args.variant], deadline)
        result["by_n"][str(n)] = per_n
        print(json.dumps(jsonable(result["by_n"][str(n)]), indent=1), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "obstacles" if args.variant == "mapped" else f"obstacles_{args.variant}"
    (args.out / f"{stem}.json").write_text(json.dumps(jsonable(result), indent=2))
    given = sys.argv[1:] if argv is None else argv
    command = "python -m swarm_tools.bench.obstacles " + " ".join(given)
    title = "" if args.variant == "mapped" else f", {args.variant}"
    (args.out / f"{stem}.md").write_text(markdown(result, command.strip(), title))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
