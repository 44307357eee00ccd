"""``swarm sim``: run a simulated fleet until SIGINT or SIGTERM."""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import sys
from pathlib import Path
from typing import Any

from sim_bridge.config import FleetConfig
from sim_bridge.control import ControlTokenError
from sim_bridge.fleet import BindError, Fleet
from sim_bridge.sharded import ShardedFleet, WorkerFailedError
from sim_bridge.shards import auto_workers, plan_shards
from swarm_common.config import cli_number, load_model, model_from_mapping
from swarm_common.gc_tuning import freeze_after_start
from swarm_common.logs import setup_logging
from swarm_common.mavlink_signing import SigningKeyError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="YAML fleet file")
    p.add_argument("--vehicles", type=cli_number(1, 244, integer=True), help="number of vehicles")
    p.add_argument("--persona", choices=["px4", "ardupilot"], help="autopilot persona")
    p.add_argument(
        "--speed", type=cli_number(0, 100, above=True), help="simulated seconds per wall second"
    )
    p.add_argument("--ready-after", type=cli_number(0), help="seconds from boot until ready to arm")
    p.add_argument(
        "--control-port", type=cli_number(1, 65535, integer=True),
        help="UDP port for run-time fault injection (loopback; each request carries the token)",
    )  # fmt: skip
    p.add_argument(
        "--control-token", type=Path,
        help="file (mode 0600) with the control secret; default: a fresh one (its path logged)",
    )  # fmt: skip
    p.add_argument("--tap-file", help="write every message in and out as JSON lines here")
    p.add_argument(
        "--workers", type=cli_number(1, 16, integer=True),
        help="processes sharing the vehicles (default: 1 up to 150 vehicles, else one per CPU)",
    )  # fmt: skip


def config_from_args(args: argparse.Namespace) -> FleetConfig:
    """The fleet file with the command line over it. The wire tap keeps no records in memory:
    nothing outside this process can read them, and at ~0.7 kB a record its default capacity
    grew the simulator by ~170 MB (the soak); ``--tap-file`` (or ``tap.file``) still writes them."""
    cfg = load_model(args.config, FleetConfig) if args.config else FleetConfig()
    over: dict[str, Any] = {}
    keys = ("vehicles", "persona", "speed", "ready_after", "control_port", "control_token")
    for key in (*keys, "workers"):
        value = getattr(args, key, None)
        if value is not None:
            over[key] = value
    over["tap"] = {"capacity": 0, "file": args.tap_file or cfg.tap.file}
    return model_from_mapping({**cfg.model_dump(), **over}, FleetConfig, "command line")


def workers_for(cfg: FleetConfig) -> int:
    """The workers asked for, else :func:`sim_bridge.shards.auto_workers` for this host."""
    return cfg.workers or auto_workers(cfg.vehicles, os.cpu_count() or 1)


async def serve(cfg: FleetConfig) -> None:
    """Run until a signal; every socket is closed before returning. Raises
    :class:`BindError` (nothing left bound) when a port is taken, :class:`WorkerFailedError`
    when a worker cannot start or ends on its own."""
    workers = workers_for(cfg)
    fleet: Fleet | ShardedFleet = (
        ShardedFleet(cfg, plan_shards(cfg.vehicles, workers)) if workers > 1 else Fleet(cfg)
    )
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await fleet.start()
    except BaseException:
        await fleet.close()
        raise
    freeze_after_start()  # the fleet's objects live as long as the process
    try:
        await fleet.run(stop)
    finally:
        await fleet.close()
        print("sim: stopped; all sockets closed", flush=True)
    if isinstance(fleet, ShardedFleet) and fleet.failed is not None:
        raise WorkerFailedError(1, fleet.failed)


def main(args: argparse.Namespace) -> int:
    """Exit status 0 after a signal; 2 (one line on stderr) when a port cannot be bound or
    a signing key cannot be used; 1 when a worker ended on its own."""
    cfg = config_from_args(args)
    setup_logging(args, cfg.log_level)
    try:
        asyncio.run(serve(cfg))
    except BindError as err:
        print(f"swarm sim: cannot bind {err.strerror}", file=sys.stderr, flush=True)
        return 2
    except (SigningKeyError, ControlTokenError) as err:
        print(f"swarm sim: {err}", file=sys.stderr, flush=True)
        return 2
    except WorkerFailedError as err:
        print(f"swarm sim: {err}", file=sys.stderr, flush=True)
        return err.code
    return 0
