"""``swarm record --config FLEET [--out DIR]``: record a swarm flown by someone else.

The same recording as ``swarm fleet`` writes (:mod:`swarm_tools.fleet.recording`:
``states.csv``, ``events.csv``, ``meta.json``), of whatever the operator station hears
over Zenoh at the fleet file's endpoints, with its keys; nothing is started or commanded.
It runs until Ctrl-C (or SIGTERM) or ``--duration`` s; ``swarm report DIR`` then reports
on it. Exit status 0 when at least one state was recorded, 1 when none was.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path as FsPath
from typing import Literal

from swarm_common.config import cli_number, load_model
from swarm_common.logs import setup_logging
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.recording import Recorder, meta_for
from swarm_tools.fleet.watcher import SwarmWatcher


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="fleet file: swarm, endpoints, keys, path")
    p.add_argument("--out", default="out/record", help="folder of the recording")
    p.add_argument(
        "--duration", type=cli_number(0, above=True), help="s to record (default: until Ctrl-C)"
    )
    p.add_argument("--rate", type=cli_number(0.1, 100), help="Hz (default: the fleet file's)")


def main(args: argparse.Namespace) -> int:
    cfg = load_model(args.config, FleetRunConfig)
    setup_logging(args, cfg.log_level)
    rate = args.rate or cfg.record_rate
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    keys = str(cfg.keys_dir().resolve())
    mode: Literal["peer", "client"] = "client" if cfg.zenoh.topology == "router" else "peer"
    c = cfg.companion
    meta = meta_for(c.swarm, cfg.vehicles, c.law, c.mission, cfg.thresholds, rate)
    out = FsPath(args.out)
    deadline = time.monotonic() + args.duration if args.duration else None
    with SwarmWatcher(c.swarm, cfg.observer_endpoints(), mode, cfg.security(keys)) as watcher:
        recorder = Recorder(watcher, out, meta)
        print(f"record: swarm {c.swarm} into {out} (Ctrl-C ends)", file=sys.stderr, flush=True)
        try:
            while not stop.wait(1.0 / rate):
                recorder.sample()
                if deadline is not None and time.monotonic() >= deadline:
                    break
        finally:
            recorder.mark_end()
            recorder.close()
    if recorder.failed is not None:
        print(f"record: stopped writing: {recorder.failed}", file=sys.stderr)
    print(f"record: {recorder.rows} states in {out / 'states.csv'}", file=sys.stderr)
    return 0 if recorder.rows and recorder.failed is None else 1
