"""Formation quality over many seeded starts (issue 2 §5), both law modes side by side.

    python -m swarm_tools.bench.formation_quality [--seeds 200] [--workers 2] [--out DIR]
        [--only TEXT] [--until HH:MM] [--first-seed K]

Suites: the paper's case (N = 25, Rc = 300 m, R = 150 m, Vmax = 5 m/s, 1 s steps) in both
modes on the line and the sine path (paper mode runs ≥ 20,000 steps or to the path's end),
and with the appendix's exact start and 100 path points; the distributed mode at N = 10,
50 and 100; and with 200 ms delay plus 20 % loss at a 10 Hz update rate; the companion's
publish_every 1, 2 and 4 at 20 Hz, in that lossy suite and at 20 Hz with the same delay and
loss, with and without publish_repeat, on a shorter line (``--only publish_every``). Writes
``formation_quality.json`` and ``formation_quality.md`` to ``--out`` (default
docs/benchmarks). ``--until`` (UTC): each suite keeps the seeds finished
by then (the table's columns say how many ran; a suite with none is left out).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from swarm_common.config import load_model
from swarm_tools.analysis.jsonio import jsonable
from swarm_tools.bench.until import deadline_at, map_until
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.evaluate import aggregate
from swarm_tools.formation_sim.runner import run_experiment

BASE = Path(__file__).resolve().parents[2] / "config" / "formation_paper.yaml"


def suites(seeds: int) -> dict[str, dict[str, Any]]:
    """Name → overrides of the paper config."""
    line_only = {"missions": {"line": _paper_missions()["line"]}}
    return {
        "distributed N=25": {"mode": "distributed"},
        "paper N=25": {"mode": "paper"},
        "distributed N=10": {"n": 10, **line_only},
        "distributed N=50": {"n": 50, **line_only},
        "distributed N=100": {"n": 100, **line_only},
        # The appendix's exact start (round(rand(N,2)*100), no minimum spacing) and its 100
        # path points (0:10:990 on the diagonal), beside the spaced start above.
        "paper N=25, paper's exact start": {"mode": "paper", **_exact()},
        "distributed N=25, paper's exact start": {"mode": "distributed", **_exact()},
        "distributed N=25, 10 Hz, 200 ms delay, 20 % loss": {
            "dt": 0.1,
            "comms": {"update_rate": 10.0, "delay": 0.2, "loss": 0.2, "stale_after": 1.0},
            **line_only,
        },
        **_publish_every_suites(),
    }


def _publish_every_suites() -> dict[str, dict[str, Any]]:
    """The companion's ``publish_every`` 1, 2 and 4 at 20 Hz (dt 0.05), at 20 Hz and at
    10 Hz with 200 ms delay and 20 % loss, and with ``publish_repeat`` (an urgent or changed
    state once more at the next update) under loss; on a shorter line (200 m × 200 m: the
    20 Hz runs are costly), stale_after 1 s as the companion's."""
    line = {**_paper_missions()["line"]}
    line["path"] = {**line["path"], "end": (200.0, 200.0)}
    out: dict[str, dict[str, Any]] = {}
    lossy = {"delay": 0.2, "loss": 0.2}
    rates = {
        "20 Hz": ({"update_rate": 20.0}, 0.05, ()),
        "10 Hz, 200 ms delay, 20 % loss": ({"update_rate": 10.0, **lossy}, 0.1, (2,)),
        "20 Hz, 200 ms delay, 20 % loss": ({"update_rate": 20.0, **lossy}, 0.05, (2, 4)),
    }
    for label, (comms, dt, repeated) in rates.items():
        for every in (1, 2, 4):
            for repeat in (False, True) if every in repeated else (False,):
                name = f"{label}, repeat" if repeat else label
                out[f"distributed N=25, {name}, publish_every {every}"] = {
                    "dt": dt,
                    "max_time": 600.0,
                    "comms": {**comms, "stale_after": 1.0, "publish_every": every,
                              "publish_repeat": repeat},
                    "missions": {"line": line},
                }  # fmt: skip
    # At 4 the 10 Hz lossy suite never formed (states 0.4 s apart, stale_after 1 s: two lost
    # in a row drop the sender), and the rule now refuses it (companion.publish_rule);
    # stale_after 2 s outlasts two lost in a row.
    lossy10 = out.pop("distributed N=25, 10 Hz, 200 ms delay, 20 % loss, publish_every 4")
    out["distributed N=25, 10 Hz, 200 ms delay, 20 % loss, publish_every 4, stale_after 2 s"] = {
        **lossy10, "comms": {**lossy10["comms"], "stale_after": 2.0},
    }  # fmt: skip
    return out


def _exact() -> dict[str, Any]:
    line = {**_paper_missions()["line"]}
    line["path"] = {"kind": "line", "start": (0.0, 0.0), "end": (990.0, 990.0),
                    "spacing": 10.0 * 2**0.5}  # fmt: skip
    return {"start": {"size": 100.0, "offset": (0.0, 0.0), "rounded": True},
            "missions": {"line": line}}  # fmt: skip


def _paper_missions() -> dict[str, Any]:
    return load_model(BASE, FormationSimConfig).model_dump()["missions"]


def _chunk(args: tuple[dict[str, Any], int, int]) -> dict[str, list[dict[str, Any]]]:
    data, first, count = args
    cfg = FormationSimConfig.model_validate({**data, "seed": first, "seeds": count})
    result = run_experiment(cfg, None, plot=False, log=False)
    return {name: m["runs"] for name, m in result["missions"].items()}


def run_suite(
    overrides: dict[str, Any],
    seeds: int,
    workers: int,
    deadline: float | None = None,
    first: int = 0,
) -> dict[str, Any]:
    base = load_model(BASE, FormationSimConfig).model_dump()
    data = {**base, **overrides}
    per = max(1, seeds // (workers * (4 if deadline is None else 12)))
    jobs = [(data, first + s, min(per, seeds - s)) for s in range(0, seeds, per)]
    started = time.perf_counter()
    runs: dict[str, list[dict[str, Any]]] = {}
    for part in map_until(_chunk, jobs, workers, deadline):
        for name, r in part.items():
            runs.setdefault(name, []).extend(r)
    for mission_runs in runs.values():
        for run in mission_runs:
            run.pop("waypoint_times_s", None)  # per-waypoint lists: see a single run's metrics
    return {
        "config": {k: data[k] for k in ("mode", "n", "dt", "comms")},
        "wall_time_s": time.perf_counter() - started,
        "missions": {name: {"aggregate": aggregate(r), "runs": r} for name, r in runs.items()},
    }


ROWS = [
    ("runs", "runs", None),
    ("formed (fraction)", "formed_fraction", None),
    ("within 3 × T* and safe (fraction)", "meets_targets_fraction", None),
    ("T* (s), median", "tstar_s", "median"),
    ("time to form ÷ T*, median", "form_ratio", "median"),
    ("time to form ÷ T*, p95", "form_ratio", "p95"),
    ("time to form ÷ T*, worst", "form_ratio", "worst"),
    ("time to form (s), median", "time_to_form_s", "median"),
    (
        "appendix's own test passed at the first point (fraction)",
        "appendix_converged_fraction",
        None,
    ),
    ("appendix's own test first passed (s), median", "appendix_converged_s", "median"),
    ("appendix's own test first passed (s), worst", "appendix_converged_s", "worst"),
    ("min separation (m), worst", "min_separation_m", "worst"),
    ("min separation once formed ÷ chord, worst", "min_separation_formed_ratio", "worst"),
    ("transit gap CV max, median", "transit_gap_cv_max", "median"),
    ("transit gap CV max, worst", "transit_gap_cv_max", "worst"),
    ("transit centroid to path ÷ R, worst", "transit_centroid_path_error_max_rel", "worst"),
    ("transit within targets (fraction)", "transit_ok_fraction", None),
    ("λ2 of the Rc graph once formed, median", "lambda2_formed", "median"),
    ("states sent per vehicle-second, median", "states_per_vehicle_s", "median"),
    ("final gap CV, median", "final_gap_cv", "median"),
    ("final radius RMS ÷ R, median", "final_radius_rms_rel", "median"),
    ("arrived (fraction)", "arrived_fraction", None),
    ("time per waypoint (s), median", "time_per_waypoint_median_s", "median"),
]


def _cell(agg: dict[str, Any], key: str, stat: str | None) -> str:
    v = agg.get(key)
    if stat is not None:
        v = None if v is None else v.get(stat)
    if v is None:
        return "—"
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def markdown(results: dict[str, Any], seeds: int, command: str) -> str:
    cols = [(s, m) for s, r in results.items() for m in r["missions"]]
    head = "| metric | " + " | ".join(f"{s}, {m}" for s, m in cols) + " |"
    lines = [
        "# Formation quality",
        "",
        f"Produced by `{command}` (up to {seeds} seeded starts per column; the same seeds, hence",
        "the same starts, in every column of the same N). Targets (issue 2 §5): form (gap CV",
        "≤ 0.02 and radius RMS ≤ 1 % of R, held 10 s) within 3 × T*; separation never below the",
        "safety distance (5 m) and ≥ 0.9 × the ideal chord once formed; in transit gap CV ≤ 0.05",
        "and centroid within 5 % of R of the path.",
        "",
        head,
        "|" + "---|" * (len(cols) + 1),
    ]
    for label, key, stat in ROWS:
        cells = [_cell(results[s]["missions"][m]["aggregate"], key, stat) for s, m in cols]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Wall time per suite (s): "
        + ", ".join(f"{s}: {r['wall_time_s']:.0f}" for s, r in results.items()),
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", help="run only suites whose name contains this")
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks"))
    ap.add_argument("--until", help="HH:MM UTC: keep the seeds finished by then")
    ap.add_argument("--first-seed", type=int, default=0, help="seeds from this one on (0)")
    args = ap.parse_args()
    deadline = deadline_at(args.until)
    results = {}
    for name, overrides in suites(args.seeds).items():
        if args.only and args.only not in name:
            continue
        if deadline is not None and time.time() >= deadline:
            break
        print(f"running {name} …", flush=True)
        results[name] = run_suite(overrides, args.seeds, args.workers, deadline, args.first_seed)
        if not results[name]["missions"]:
            del results[name]
            break
        for mission, m in results[name]["missions"].items():
            agg = m["aggregate"]
            print(
                f"  {mission}: formed {agg['formed_fraction']:.3f}, "
                f"ratio median {_cell(agg, 'form_ratio', 'median')} "
                f"worst {_cell(agg, 'form_ratio', 'worst')}",
                flush=True,
            )
        # written after every suite: a part survives
        _write(args.out, results, args.seeds, args.only, args.until, args.first_seed)
    print(f"wrote {args.out / 'formation_quality.md'}")


def _write(
    out: Path,
    results: dict[str, Any],
    seeds: int,
    only: str | None = None,
    until: str | None = None,
    first: int = 0,
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "formation_quality.json").write_text(json.dumps(jsonable(results), indent=1))
    command = f"python -m swarm_tools.bench.formation_quality --seeds {seeds}"
    command += "" if only is None else f" --only '{only}'"
    command += "" if until is None else f" --until {until}"
    command += f" --first-seed {first}" if first else ""
    (out / "formation_quality.md").write_text(markdown(results, seeds, command))


if __name__ == "__main__":
    main()
