"""Issue 12 §2 scenarios on the multi-host test bed (root): one flight each, one table.

``python -m swarm_tools.bench.netbed [--config F] [--vehicles N] [--only a,b,d] [--prefix P]
--out DIR``

* a: 30 % loss per direction and 200 ms one-way delay on every link between the swarm's hosts
* b: a partition into two halves for 10 s, 5 s into transit, then the heal
* c: the fleet as clients of two meshed routers on their own hosts; 5 s into transit the
  host of router 1 is lost (its link down): its clients move to router 0
* d: companion 0's wall clock 2 s ahead
* base: the same flight unimpaired, for the ratios

Writes ``DIR/netbed.md`` and
``DIR/netbed.json``; each flight's recording and report are in ``DIR/<scenario>``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
from pathlib import Path as FsPath
from typing import Any

from swarm_common.config import load_model, model_from_mapping
from swarm_tools.analysis.pace import slowest_pace
from swarm_tools.fleet import report
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.flight import sim_behind
from swarm_tools.netbed.analyse import analyse
from swarm_tools.netbed.run import fly
from swarm_tools.netbed.schedule import Scenario

SCENARIOS = {
    "base": Scenario(),
    "a": Scenario(loss=0.3, delay=0.2),
    "b": Scenario(partition_after=5.0, partition_for=10.0),
    "c": Scenario(router_lost_after=5.0, router_lost=1),
    "d": Scenario(clock_offsets={0: 2.0}),
}
ROUTERS = {"c": 2}  # scenarios flown as clients of that many routers (else the file's layout)


def layout(cfg: FleetRunConfig, name: str) -> FleetRunConfig:
    """``cfg`` as scenario ``name`` flies it: clients of ``ROUTERS[name]`` routers, if any."""
    if name not in ROUTERS:
        return cfg
    zen = {**cfg.zenoh.model_dump(), "topology": "router", "routers": ROUTERS[name],
           "hosts": None}  # fmt: skip
    return model_from_mapping({**cfg.model_dump(), "zenoh": zen}, FleetRunConfig, name)


def one(cfg: FleetRunConfig, out: FsPath, sc: Scenario, prefix: str = "swnbb") -> dict[str, Any]:
    res = fly(cfg, out, sc, threading.Event(), prefix=prefix)
    row: dict[str, Any] = {"success": res.flight.success, "reason": res.flight.reason}
    try:
        m = report.build(out / "recording", out / "report", animate=False)
        row |= {k: m[k] for k in ("formed", "time_to_form_s", "arrived", "arrival_time_s",
                                  "transit_gap_cv_max", "transit_gap_cv_p95")}  # fmt: skip
        row |= analyse(out / "recording", res.events)
    except (OSError, ValueError, KeyError) as err:
        row["report"] = str(err)
    row["dropped"] = sum(max(0, v) for v in res.dropped.values())
    row["link_losses"] = link_losses(out / "logs")
    row["sim_behind"] = sim_behind(out / "logs" / "sim.log")  # its last word, if any
    row["pace"] = slowest_pace(out / "tlogs")  # the slowest autopilot clock / wall clock
    return row


def link_losses(logs: FsPath) -> int:
    """How often a companion lost its autopilot link (the wire the bed never impairs)."""
    return sum(
        f.read_text(errors="replace").count("(autopilot link lost)")
        for f in logs.glob("companion*.log")
    )


def _f(x: Any, digits: int = 2) -> str:
    if isinstance(x, float):
        return f"{x:.{digits}f}" if math.isfinite(x) else "n/a"
    return "-" if x is None else str(x)


def table(rows: dict[str, dict[str, Any]]) -> str:
    cols = [("success", 0), ("formed", 0), ("time_to_form_s", 1), ("arrival_time_s", 1),
            ("transit_gap_cv_max", 3), ("transit_gap_cv_p95", 3), ("min_separation_m", 2),
            ("agreement_after_heal_s", 1), ("split_s", 1), ("reconnect_s", 1), ("dropped", 0),
            ("link_losses", 0), ("pace", 3), ("sim_behind", 0)]  # fmt: skip
    head = "| scenario | " + " | ".join(c for c, _ in cols) + " |"
    lines = [head, "|" + "---|" * (len(cols) + 1)]
    for name, r in rows.items():
        lines.append(f"| {name} | " + " | ".join(_f(r.get(c), d) for c, d in cols) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_tools.bench.netbed")
    p.add_argument("--config", default="config/fleet_demo.yaml")
    p.add_argument("--vehicles", type=int)
    p.add_argument("--only", default="base,a,b,c,d", help="comma-separated scenario names")
    p.add_argument("--out", default="out/bench/netbed")
    p.add_argument("--prefix", default="swnbb", help="namespace name prefix")
    a = p.parse_args(argv)
    cfg = load_model(a.config, FleetRunConfig)
    over: dict[str, Any] = {"animation": False}
    if a.vehicles is not None:
        over["vehicles"] = a.vehicles
    cfg = model_from_mapping({**cfg.model_dump(), **over}, FleetRunConfig, "command line")
    out = FsPath(a.out)
    rows: dict[str, dict[str, Any]] = {}
    for name in a.only.split(","):
        rows[name] = one(layout(cfg, name), out / name, SCENARIOS[name], a.prefix)
        print(f"{name}: {json.dumps(rows[name], default=str)}", file=sys.stderr, flush=True)
    (out / "netbed.json").write_text(json.dumps(rows, indent=2, default=str))
    (out / "netbed.md").write_text(table(rows))
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
