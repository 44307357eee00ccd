"""The demo flown with the simulator's take-off drift and tracking noise on, over seeds.

Each flight is one ``swarm fleet`` run of the demo (10 companion processes over MAVLink
and Zenoh) with ``sim.realism`` enabled and its own realism seed. Per flight: the closest
approach of two airborne vehicles in any phase (3-D, climb included), the longest transit
stall and the longest on a good ring (gap CV within the transit threshold), formation and
arrival times. A flight passes when every vehicle arrived, nothing came closer than the
safety distance, and no stall on a good ring lasted longer than ``--max-stall`` s. A flight
whose simulator ran slower than real time (``--min-pace``, read from the tlogs) is void:
its vehicles flew in slow motion, which no real autopilot does; fly it again on a quieter
machine.

    python -m swarm_tools.bench.realism_flights [--flights 20] [--first 1] [--out DIR]
    python -m swarm_tools.bench.realism_flights --merge DIR1 DIR2 ...   # chunks, one summary

On a shared machine the 20 flights can be flown in chunks (``--first 11 --flights 10``,
each into its own ``--out``) and summarised together with ``--merge``.
"""

from __future__ import annotations

import argparse
import json
import math
import threading
from pathlib import Path
from typing import Any

from swarm_common.config import load_model
from swarm_tools.analysis.airborne import closest_airborne
from swarm_tools.analysis.jsonio import jsonable
from swarm_tools.analysis.metrics import percentile_summary
from swarm_tools.analysis.pace import slowest_pace
from swarm_tools.fleet import report
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.flight import Flight
from swarm_tools.fleet.recording import load

LINK_LOST = "autopilot link lost"  # the daemon's reason, in events.csv


def realism_config(base: FleetRunConfig, seed: int, name: str, **realism: float) -> FleetRunConfig:
    """``base`` with realism on (seeded, ``realism`` overriding the persona's numbers) and
    a swarm name of its own."""
    data: dict[str, Any] = base.model_dump()
    data["sim"]["realism"] = {
        **data["sim"].get("realism", {}), **realism, "enabled": True, "seed": seed,
    }  # fmt: skip
    data.update(name=name, animation=False)
    data["companion"]["swarm"] = name
    return FleetRunConfig.model_validate(data)


def fly(cfg: FleetRunConfig, folder: Path) -> dict[str, Any]:
    """One flight and what the benchmark reads of it."""
    result = Flight(cfg, folder, lambda *_: None).run(threading.Event())
    m = report.build(folder / "recording", folder / "report", animate=False)
    rec = load(folder / "recording")
    closest = closest_airborne(rec)
    safety = float(cfg.companion.law.safety_distance)
    return {
        "success": result.success,
        "arrived": m["arrived"],
        "closest_airborne_m": closest.distance_m,
        "closest_state": closest.state,
        "closest_pair": list(closest.pair),
        "closest_t_s": closest.t,
        "time_to_form_s": m["time_to_form_s"],
        "arrival_time_s": m["arrival_time_s"],
        "transit_gap_cv_max": m["transit_gap_cv_max"],
        "transit_stall_max_s": m["transit_stall_max_s"],
        "transit_stall_good_ring_max_s": m["transit_stall_good_ring_max_s"],
        # A loaded machine can starve the simulator: every companion then loses its link.
        "link_losses": int(sum(str(r) == LINK_LOST for r in rec.events["reason"])),
        "loop_overrun_percent": 100.0 * m["loop_overruns"] / max(1, m["loop_ticks"]),
        "autopilot_pace": slowest_pace(folder / "tlogs"),
        "safe": closest.distance_m >= safety,
    }


def _number(value: float | None) -> float:
    """A figure of a row; None (a NaN as the JSON file keeps it) is NaN again."""
    return math.nan if value is None else float(value)


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Percentiles of the benchmark's figures over ``rows``, and how many passed."""
    summary: dict[str, Any] = {
        key: percentile_summary([_number(r[key]) for r in rows], key == "closest_airborne_m")
        for key in ("closest_airborne_m", "time_to_form_s", "arrival_time_s",
                    "transit_stall_max_s", "transit_stall_good_ring_max_s", "transit_gap_cv_max")
    }  # fmt: skip
    summary["passed"] = sum(r["passes"] for r in rows)
    summary["flights"] = len(rows)
    summary["void_seeds"] = [r["seed"] for r in rows if r.get("void")]
    summary["failed_seeds"] = [r["seed"] for r in rows if not r["passes"] and not r.get("void")]
    return summary


def merge(folders: list[Path]) -> dict[str, Any]:
    """The flights of several chunks' ``realism_flights.json``, summarised together."""
    rows = [
        row
        for folder in folders
        for row in json.loads((folder / "realism_flights.json").read_text())["flights"]
    ]
    return {"flights": rows, "summary": summarise(rows)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--flights", type=int, default=20)
    p.add_argument("--first", type=int, default=1, help="the first flight's realism seed")
    p.add_argument("--merge", type=Path, nargs="+", help="summarise these chunks' folders")
    p.add_argument("--config", default="config/fleet_demo.yaml")
    p.add_argument("--max-stall", type=float, default=5.0, help="s, on a good ring")
    p.add_argument(
        "--min-pace",
        type=float,
        default=0.97,
        help="simulated s per wall s below which a flight is void",
    )
    p.add_argument("--out", type=Path, default=Path("out/bench/realism"))
    args = p.parse_args()
    if args.merge:
        print(json.dumps(jsonable(merge(args.merge)["summary"]), indent=1))
        return
    base = load_model(args.config, FleetRunConfig)
    rows = []
    for seed in range(args.first, args.first + args.flights):
        row = fly(realism_config(base, seed, f"realism{seed}"), args.out / f"seed{seed}")
        row["seed"] = seed
        row["void"] = not row["autopilot_pace"] >= args.min_pace
        row["passes"] = bool(
            row["success"] and row["safe"] and not row["void"]
            and row["transit_stall_good_ring_max_s"] <= args.max_stall
        )  # fmt: skip
        rows.append(row)
        verdict = "VOID" if row["void"] else "PASS" if row["passes"] else "FAIL"
        print(
            f"seed {seed:2d}: {verdict} (simulator pace {row['autopilot_pace']:.2f}) closest "
            f"{row['closest_airborne_m']:.2f} m ({row['closest_state']}, pair "
            f"{row['closest_pair']}) form "
            f"{row['time_to_form_s']:.1f} s arrive {row['arrival_time_s']:.1f} s stall "
            f"{row['transit_stall_max_s']:.1f} s (good ring "
            f"{row['transit_stall_good_ring_max_s']:.1f} s) gap CV max "
            f"{row['transit_gap_cv_max']:.3f} overruns "
            f"{row['loop_overrun_percent']:.2f} % link losses {row['link_losses']}",
            flush=True,
        )
    summary = summarise(rows)
    print(json.dumps(jsonable(summary), indent=1))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "realism_flights.json").write_text(
        json.dumps(jsonable({"flights": rows, "summary": summary}), indent=1)
    )


if __name__ == "__main__":
    main()
