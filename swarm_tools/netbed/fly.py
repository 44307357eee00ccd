"""``python -m swarm_tools.netbed.fly --config FILE [options]``: a fleet flight across hosts.

Each companion on its own network namespace, the simulator on another, the launcher on an
``operator`` host, all joined by a bridge (root required). ``--loss`` and ``--delay``
impair every link between the swarm's hosts, ``--partition-after`` cuts the swarm in two
halves once it is in transit (``--partition-for`` s), ``--clock-offset V:S`` runs companion
V with its wall clock S s off. ``--routers K`` flies the companions as clients of K meshed
routers, each on its own host, and ``--lose-router-after S`` takes router ``--lose-router``'s
host off the network S s into transit. ``--cleanup`` only removes a crashed run's namespaces.
Exit status: 0 when the flight succeeded and the report finds the circle formed, 1 if not,
2 on a bad fleet file or when not root, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from pathlib import Path as FsPath

from swarm_common.config import ConfigError, load_model, model_from_mapping
from swarm_tools.fleet.cli import _Printer
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.netbed.bed import cleanup
from swarm_tools.netbed.ip import missing_tools
from swarm_tools.netbed.plan import DEFAULT_PREFIX
from swarm_tools.netbed.schedule import Scenario


def _offset(text: str) -> tuple[int, float]:
    vehicle, _, seconds = text.partition(":")
    return int(vehicle), float(seconds)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m swarm_tools.netbed.fly", description=__doc__)
    p.add_argument("--config", help="YAML fleet file (config/fleet_*.yaml)")
    p.add_argument("--out", default="out/netbed", help="folder: recording, report, logs")
    p.add_argument("--vehicles", type=int, help="override the number of vehicles")
    p.add_argument("--loss", type=float, default=0.0, help="per-direction loss, 0-1")
    p.add_argument("--delay", type=float, default=0.0, help="s one way on Zenoh links")
    p.add_argument("--partition-after", type=float, help="s after transit begins")
    p.add_argument("--partition-for", type=float, default=10.0, help="s")
    p.add_argument("--resume-after", type=float, help="s after the heal: operator's start")
    p.add_argument("--no-resume", action="store_true", help="no 'start' after the heal (default)")
    p.add_argument("--clock-offset", type=_offset, action="append", default=[], help="V:S")
    p.add_argument("--routers", type=int, help="clients of K meshed routers (topology router)")
    p.add_argument("--lose-router-after", type=float, help="s after transit begins")
    p.add_argument("--lose-router", type=int, default=1, help="which router's host is lost")
    p.add_argument("--seed", type=int, default=0, help="of the loss pattern")
    p.add_argument("--prefix", default=DEFAULT_PREFIX, help="namespace name prefix")
    p.add_argument("--no-animation", action="store_true")
    p.add_argument("--cleanup", action="store_true", help="remove leftovers and exit")
    return p


def scenario(args: argparse.Namespace) -> Scenario:
    return Scenario(
        loss=args.loss, delay=args.delay, partition_after=args.partition_after,
        partition_for=args.partition_for, clock_offsets=dict(args.clock_offset), seed=args.seed,
        resume_after=None if args.no_resume else args.resume_after,
        router_lost_after=args.lose_router_after, router_lost=args.lose_router,
    )  # fmt: skip


def fleet_file(args: argparse.Namespace) -> FleetRunConfig:
    """The fleet file with the command line's overrides (:class:`ConfigError` if bad)."""
    cfg = load_model(args.config, FleetRunConfig)
    over: dict[str, object] = {}
    if args.vehicles is not None:
        over["vehicles"] = args.vehicles
    if args.routers is not None:
        zen = {**cfg.zenoh.model_dump(), "topology": "router", "routers": args.routers}
        over["zenoh"] = {**zen, "hosts": None}
    if not over:
        return cfg
    return model_from_mapping({**cfg.model_dump(), **over}, FleetRunConfig, "command line")


def main(argv: list[str] | None = None) -> int:
    from swarm_tools.fleet import report
    from swarm_tools.netbed.analyse import analyse
    from swarm_tools.netbed.run import fly

    args = parser().parse_args(argv)
    if os.geteuid() != 0 or missing_tools():
        print("netbed: needs root and the ip and tc programs", file=sys.stderr)
        return 2
    if args.cleanup:
        print(f"netbed: removed {cleanup(args.prefix) or 'nothing'}", file=sys.stderr)
        return 0
    if not args.config:
        print("netbed: --config is required", file=sys.stderr)
        return 2
    try:
        cfg = fleet_file(args)
    except ConfigError as err:
        print(f"netbed: {err}", file=sys.stderr)
        return 2
    out, stop = FsPath(args.out), threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    printer = _Printer()
    res = fly(cfg, out, scenario(args), stop, printer, printer.say, args.prefix)
    printer.done()
    print(f"netbed: {res.flight.reason}; events {res.events}", file=sys.stderr)
    formed = False
    try:
        m = report.build(out / "recording", out / "report", not args.no_animation)
        figures = analyse(out / "recording", res.events)
    except (OSError, ValueError, KeyError) as err:
        print(f"netbed: no report: {err}", file=sys.stderr)
    else:
        formed = bool(m["formed"])
        keep = ("formed", "time_to_form_s", "arrived", "transit_gap_cv_max", "min_separation_m")
        summary = {**{k: m[k] for k in keep}, **figures, "events": res.events}
        (out / "netbed_summary.json").write_text(json.dumps(summary, indent=2, default=str))
        print(f"netbed: {json.dumps(summary, default=str)}", file=sys.stderr)
    if res.flight.interrupted:
        return 130
    return 0 if res.flight.success and formed else 1


if __name__ == "__main__":
    sys.exit(main())
