"""``swarm sim``: run a simulated fleet until SIGINT or SIGTERM."""

from __future__ import annotations

import argparse
import asyncio
import signal
from typing import Any

from sim_bridge.config import FleetConfig
from sim_bridge.fleet import Fleet
from swarm_common.config import load_model, model_from_mapping


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="YAML fleet file")
    p.add_argument("--vehicles", type=int, help="number of vehicles")
    p.add_argument("--persona", choices=["px4", "ardupilot"], help="autopilot persona")
    p.add_argument("--speed", type=float, help="simulated seconds per wall second")
    p.add_argument("--ready-after", type=float, help="seconds from boot until ready to arm")
    p.add_argument("--control-port", type=int, help="UDP port for run-time fault injection")
    p.add_argument("--tap-file", help="write every message in and out as JSON lines here")


def config_from_args(args: argparse.Namespace) -> FleetConfig:
    cfg = load_model(args.config, FleetConfig) if args.config else FleetConfig()
    over: dict[str, Any] = {}
    for key in ("vehicles", "persona", "speed", "ready_after", "control_port"):
        value = getattr(args, key)
        if value is not None:
            over[key] = value
    if args.tap_file:
        over["tap"] = {**cfg.tap.model_dump(), "file": args.tap_file}
    if not over:
        return cfg
    return model_from_mapping({**cfg.model_dump(), **over}, FleetConfig, "command line")


async def serve(cfg: FleetConfig) -> None:
    """Run until a signal; every socket is closed before returning."""
    fleet = Fleet(cfg)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await fleet.start()
        await fleet.run(stop)
    finally:
        await fleet.close()
        print("sim: stopped; all sockets closed", flush=True)


def main(args: argparse.Namespace) -> int:
    try:
        asyncio.run(serve(config_from_args(args)))
    except ValueError as err:  # an unusable signing key file, say: refused, not a traceback
        if "signing key" not in str(err):
            raise
        print(f"sim: {err}", flush=True)
        return 2
    return 0
