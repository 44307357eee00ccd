"""How many companions at 20 Hz this machine flies in real time, a process each or packed.

For each fleet size N and each ``--packed`` K (0: a process per companion; K: K companions
per process, :mod:`companion.packed`), sizes and modes interleaved in one run: one
``swarm fleet`` flight (simulator, Zenoh router, the companions, recorder) of the demo
mission scaled to N (ring radius so that neighbours stay about 8 m apart and the chord at
least twice the safety distance, a 30 m path), then its report. A size passes when every
vehicle arrived, the report finds the circle formed, and loop overruns stay under 1 % of
ticks. Packed rows also give each host's threads and resident memory once built.

    python -m swarm_tools.bench.fleet_scale [--sizes 10 20 25 30 50] [--packed 0 25]
        [--out out/bench/fleet_scale]
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import threading
import time
from pathlib import Path
from typing import Any

from swarm_common.config import load_model
from swarm_tools.analysis.jsonio import jsonable
from swarm_tools.fleet import report
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.flight import Flight


def ring_radius(n: int, safety_distance: float, spacing: float = 8.0) -> float:
    """R for N vehicles: about ``spacing`` apart along the ring, and the chord
    2R·sin(π/N) at least twice the safety distance (at least 20 m)."""
    chord_floor = safety_distance / math.sin(math.pi / n) if n > 1 else 0.0
    return max(20.0, spacing * n / (2 * math.pi), chord_floor)


def _config(n: int, base: FleetRunConfig, packed: int = 0) -> FleetRunConfig:
    radius = ring_radius(n, base.companion.law.safety_distance)
    data: dict[str, Any] = base.model_dump()
    data.update(vehicles=n, name=f"scale{n}", time_limit=300.0, linger=1.0, animation=False)
    data["packed"] = packed
    data["zenoh"] = {"topology": "router", "host": "127.0.0.1", "base_port": 47000}
    data["sim"]["ports"] = {
        **data["sim"]["ports"], "api_local": 42000, "api_remote": 43000, "gcs_local": None,
    }  # fmt: skip
    data["sim"]["homes"] = {"layout": "random_box", "size": 6.0 * math.sqrt(n), "min_spacing": 4}
    comp = data["companion"]
    comp["swarm"] = f"scale{n}"
    comp["law"] = {**comp["law"], "radius": radius, "comm_range": 3 * radius}
    half = 3.0 * math.sqrt(n)
    comp["mission"]["path"] = {"kind": "line", "start": [half, half], "end": [half + 30, half]}
    comp["safety"]["geofence"] = {"min_alt": 2, "max_alt": 40, "centre": [half, half],
                                  "radius": radius + 100}  # fmt: skip
    return FleetRunConfig.model_validate(data)


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _usage(logs: Path) -> list[str]:
    """What each packed host said of itself once built (threads, resident memory)."""
    lines = []
    for log in sorted(logs.glob("pack*.log")):
        lines += [f"{log.stem}: {ln.split('packed: ', 1)[1]}" for ln in log.read_text(
            errors="replace").splitlines() if "packed: " in ln]  # fmt: skip
    return lines


def measure(n: int, base: FleetRunConfig, out: Path, packed: int = 0) -> dict[str, Any]:
    cfg = _config(n, base, packed)
    folder = out / (f"n{n}" if packed == 0 else f"n{n}_packed{packed}")
    cpu0, t0 = _cpu_children(), time.monotonic()
    result = Flight(cfg, folder, lambda *_: None).run(threading.Event())
    wall, cpu = time.monotonic() - t0, _cpu_children() - cpu0
    m = report.build(folder / "recording", folder / "report", animate=False)
    ticks = max(1, m["loop_ticks"])
    row = {
        "vehicles": n,
        "packed": packed,
        "radius_m": cfg.companion.law.radius,
        "hosts": _usage(folder / "logs"),
        "success": result.success,
        "reason": result.reason,
        "formed": m["formed"],
        "arrived": m["arrived"],
        "time_to_form_s": m["time_to_form_s"],
        "transit_gap_cv_max": m["transit_gap_cv_max"],
        "min_separation_m": m["min_separation_m"],
        "loop_overrun_percent": 100.0 * m["loop_overruns"] / ticks,
        "wall_s": wall,
        "children_cores": cpu / wall,
    }
    row["passes"] = bool(
        result.success and m["formed"] and m["arrived"] and row["loop_overrun_percent"] < 1.0
    )
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 25, 30, 50])
    p.add_argument("--packed", type=int, nargs="+", default=[0], help="K per process; 0: one")
    p.add_argument("--config", default="config/fleet_demo.yaml", help="the mission to scale")
    p.add_argument("--out", type=Path, default=Path("out/bench/fleet_scale"))
    args = p.parse_args()
    base = load_model(args.config, FleetRunConfig)
    rows = []
    for n in args.sizes:
        for k in args.packed:
            row = measure(n, base, args.out, min(k, n))
            rows.append(row)
            _print(row)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fleet_scale.json").write_text(json.dumps(jsonable(rows), indent=1))


def _print(row: dict[str, Any]) -> None:
    n, k = row["vehicles"], row["packed"]
    print(
        f"N={n:3d} {'packed ' + str(k) if k else 'processes'}: "
        f"{'PASS' if row['passes'] else 'FAIL'} formed {row['formed']} "
        f"({row['time_to_form_s']:.1f} s) arrived {row['arrived']} overruns "
        f"{row['loop_overrun_percent']:.2f} % transit gap CV max "
        f"{row['transit_gap_cv_max']:.3f} cores {row['children_cores']:.2f} "
        f"({row['reason']}) {'; '.join(row['hosts'])}",
        flush=True,
    )


if __name__ == "__main__":
    main()
