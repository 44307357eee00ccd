"""``swarm monitor``: a live terminal view of the swarm as an operator station hears it.

Per vehicle: daemon state, mission phase, position, speed, neighbours, age and rate of its
state messages (link health), rejected messages and loop overruns; for the swarm: spacing
(gap CV), radius error and minimum separation. ``--once`` prints one table and exits.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from companion.mission.path import Path
from swarm_common.config import cli_number, load_model
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.progress import summarise
from swarm_tools.fleet.watcher import SwarmWatcher
from swarm_tools.security_args import security_arguments, security_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="fleet file: swarm, endpoints, path and radius from it")
    p.add_argument("--swarm", default="alpha")
    security_arguments(p, roster=True, required=False)  # with --config: the fleet's
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint (repeatable)")
    p.add_argument("--client", action="store_true", help="connect as a client of a router")
    p.add_argument(
        "--radius", type=cli_number(0, above=True), default=20.0, help="m, without --config"
    )
    p.add_argument("--rate", type=cli_number(0.01, 100), default=2.0, help="refreshes per second")
    p.add_argument("--once", action="store_true", help="print one view after --wait s, exit")
    p.add_argument(
        "--wait", type=cli_number(0, 3600), default=2.0, help="s to listen before --once prints"
    )
    p.add_argument(
        "--duration", type=cli_number(0, above=True), help="s to run (default: until Ctrl-C)"
    )


def render(watcher: SwarmWatcher, path: Path | None, radius: float, rates: dict[int, float]) -> str:
    """The whole view as text."""
    now = time.monotonic()
    alive, statuses = watcher.alive, watcher.statuses
    s = summarise(watcher.latest, watcher.status, alive, path, radius, now)
    lines = [s.line(0.0, None).split("] ", 1)[1], ""]
    lines.append(
        f"{'id':>3} {'state':<10} {'ph':>2} {'north':>8} {'east':>8} {'alt':>6} {'speed':>5} "
        f"{'nbrs':>4} {'age ms':>7} {'Hz':>5} {'rej':>4} {'ovr':>4}"
    )
    for vid in sorted(set(watcher.latest) | set(statuses) | alive):
        st = statuses.get(vid)
        heard = watcher.latest.get(vid)
        if heard is not None:
            m = heard.msg
            pos = f"{m.pos[0]:8.1f} {m.pos[1]:8.1f} {-m.pos[2]:6.1f} {math.hypot(*m.vel[:2]):5.1f}"
            age = f"{(now - heard.received) * 1000:7.0f}"
        else:
            pos, age = f"{'-':>8} {'-':>8} {'-':>6} {'-':>5}", f"{'-':>7}"
        state, phase, nbrs, rej, ovr = (
            ("-",) * 5
            if st is None
            else (st.state, st.phase, st.neighbours, sum(st.rejects.values()), st.overruns)
        )
        lines.append(
            f"{vid:>3} {state!s:<10} {phase!s:>2} {pos} {nbrs!s:>4} {age} "
            f"{rates.get(vid, 0.0):5.1f} {rej!s:>4} {ovr!s:>4}"
            + ("" if vid in alive else "  (gone)")
        )
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    swarm, connect, client = args.swarm, args.connect, args.client
    path: Path | None = None
    radius = args.radius
    if args.config:
        cfg = load_model(args.config, FleetRunConfig)
        args.vehicles = args.vehicles or cfg.vehicles
        swarm, connect = cfg.companion.swarm, connect or cfg.observer_endpoints()
        client = client or cfg.zenoh.topology == "router"
        path, radius = cfg.companion.mission.path.build(), cfg.companion.law.radius
    tty = sys.stdout.isatty() and not args.once
    end = time.monotonic() + (args.wait if args.once else args.duration or math.inf)
    counts: dict[int, int] = {}
    rates: dict[int, float] = {}
    if args.config and not (args.keys or args.insecure):
        sec = cfg.security(str(cfg.keys_dir()))
    else:
        sec = security_from_args(args)
    with SwarmWatcher(swarm, connect, "client" if client else "peer", sec) as watcher:
        last = time.monotonic()
        while True:
            time.sleep(1.0 / args.rate if not args.once else args.wait)
            for heard in watcher.poll():
                counts[heard.msg.vehicle] = counts.get(heard.msg.vehicle, 0) + 1
            now = time.monotonic()
            rates = {v: c / max(now - last, 1e-3) for v, c in counts.items()}
            counts, last = {}, now
            text = render(watcher, path, radius, rates)
            print(("\x1b[H\x1b[2J" if tty else "") + text, flush=True)
            if now >= end:
                return 0
