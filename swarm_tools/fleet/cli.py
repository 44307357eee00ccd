"""``swarm fleet --config FILE [--out DIR]``: fly a swarm, record it, report on it.

The autopilots are simulated (the launcher starts ``swarm sim``) or, with ``autopilots:
external`` in the fleet file, someone else's (real or SITL, per-vehicle URLs and ids).

Exit status: 0 when every vehicle arrived (companions restarted in flight included) and
the report finds the circle formed; 1 when the mission failed: a vehicle was given up on,
the time limit passed, a child ended during start-up, the simulator or router ended, or
the circle did not form; 2 when the fleet file is bad or a port it assigns is busy
(nothing is started then); 130 when interrupted (everything is still stopped cleanly,
and what was recorded is still reported). A second Ctrl-C kills the children at once.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path as FsPath
from typing import Any

from swarm_common.config import cli_number, load_model, model_from_mapping
from swarm_common.logs import setup_logging
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.ports import PortBusyError, check_free
from swarm_tools.fleet.progress import SwarmSummary


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="YAML fleet file (config/fleet_*.yaml)")
    p.add_argument("--out", default="out/fleet", help="folder: recording, report, logs")
    p.add_argument(
        "--vehicles", type=cli_number(1, 244, integer=True), help="override the number of vehicles"
    )
    p.add_argument(
        "--packed",
        type=cli_number(0, 244, integer=True),
        metavar="K",
        help="rehearsal: K companions per process (0: one each)",
    )
    p.add_argument("--no-report", action="store_true", help="record only")
    p.add_argument("--no-animation", action="store_true", help="report without the GIF")


class _Printer:
    """One progress line: rewritten in place on a terminal, every 5 s into a file."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self._next = 0.0

    def __call__(self, summary: SwarmSummary, elapsed: float, remaining: float | None) -> None:
        text = summary.line(elapsed, remaining)
        if self.tty:
            sys.stderr.write("\r\x1b[2K" + text)
            sys.stderr.flush()
        elif time.monotonic() >= self._next:
            self._next = time.monotonic() + 5.0
            print(text, file=sys.stderr, flush=True)

    def say(self, line: str) -> None:
        """A line of its own (a fault), above the progress line."""
        print(("\r\x1b[2K" if self.tty else "") + line, file=sys.stderr, flush=True)

    def done(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def _config(args: argparse.Namespace) -> FleetRunConfig:
    cfg = load_model(args.config, FleetRunConfig)
    over: dict[str, Any] = {}
    if args.vehicles is not None:
        over["vehicles"] = args.vehicles
    if args.packed is not None:
        over["packed"] = args.packed
    if args.no_report:
        over["report"] = False
    if args.no_animation:
        over["animation"] = False
    if not over:
        return cfg
    return model_from_mapping({**cfg.model_dump(), **over}, FleetRunConfig, "command line")


def main(args: argparse.Namespace) -> int:
    from swarm_tools.fleet import report
    from swarm_tools.fleet.flight import Flight

    cfg = _config(args)
    setup_logging(args, cfg.log_level)
    try:
        check_free(cfg.bound_ports())
    except PortBusyError as err:
        print(f"swarm fleet: {err}", file=sys.stderr)
        return 2
    out = FsPath(args.out)
    stop = threading.Event()

    def on_signal(*_: object) -> None:
        if stop.is_set():
            raise KeyboardInterrupt  # second signal: the finally clauses kill the children
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    printer = _Printer()
    kind = "external autopilots" if cfg.external else f"{cfg.persona} vehicles"
    print(f"fleet: {cfg.vehicles} {kind}, output in {out}", file=sys.stderr)
    result = Flight(cfg, out, printer, printer.say).run(stop)
    printer.done()
    codes = ", ".join(f"{k} {v}" for k, v in sorted(result.exit_codes.items()))
    print(f"fleet: {result.reason} (stopped: {codes})", file=sys.stderr, flush=True)
    formed = arrived = False
    if cfg.report and (out / "recording" / "states.csv").exists():
        try:
            m = report.build(
                out / "recording", out / "report", cfg.animation and not result.interrupted
            )
            formed, arrived = bool(m["formed"]), bool(m["arrived"])
            print(
                f"fleet: report in {out / 'report'}: formed {formed} "
                f"({m['time_to_form_s']:.1f} s), arrived {arrived}",
                file=sys.stderr,
            )
            warning = report.host_warning(m)
            if warning:
                print(f"fleet: {warning}", file=sys.stderr)
        except (OSError, ValueError, KeyError) as err:
            print(f"fleet: no report: {err}", file=sys.stderr)
    if result.interrupted:
        return 130
    return 0 if result.success and (formed or not cfg.report) else 1
