"""The ``swarm`` command: one entry point, one subcommand per job.

Each subcommand is a module with ``add_arguments(parser)`` and ``main(args) -> int``;
every one also takes ``-v``/``-q`` (the log level, from the config where there is one).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from swarm_common.config import ConfigError
from swarm_common.logs import setup_logging, verbosity_arguments

# (name, module, help), in the order ``swarm --help`` lists them.
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("formation", "swarm_tools.formation_sim.cli", "offline swarm simulator of the control law"),
    ("sim", "sim_bridge.cli", "simulated MAVLink autopilots (PX4 or ArduPilot), a fleet"),
    ("companion", "companion.cli", "one vehicle's companion daemon (MAVLink + Zenoh)"),
    ("packed", "companion.packed_cli", "rehearsals: several vehicles' companions in one process"),
    ("warmup", "companion.warmup", "compile the companion's kernels into the disk cache"),
    ("cmd", "swarm_tools.operator", "send an operator command to the swarm over Zenoh"),
    ("fleet", "swarm_tools.fleet.cli", "fly a simulated fleet: simulator + companions + report"),
    ("record", "swarm_tools.record", "record a swarm flying without `swarm fleet`"),
    ("report", "swarm_tools.fleet.report_cli", "metrics, plots and animation of a flight"),
    ("replay", "swarm_tools.replay", "play per-vehicle tlogs back as MAVLink to a port"),
    ("monitor", "swarm_tools.monitor", "live view of the swarm over Zenoh (--web: a map)"),
    ("router", "swarm_tools.router", "a Zenoh router for companions in client mode"),
    ("keys", "swarm_tools.keys", "the swarm CA, certificates and MAVLink signing keys"),
    ("config", "swarm_tools.config_cli", "the example configs: list, show, copy"),
)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("swarm-companion")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm", description="Drone-swarm circle formation.")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    for name, module_name, text in COMMANDS:
        module = importlib.import_module(module_name)
        s = sub.add_parser(name, help=text, description=text)
        module.add_arguments(s)
        verbosity_arguments(s)
        s.set_defaults(func=module.main)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``swarm``; a config error prints its file, key and expectation, exit status 2."""
    args = _parser().parse_args(argv)
    setup_logging(args)  # a command with a config sets its own level again from it
    try:
        code: int = args.func(args)
        return code
    except ConfigError as err:
        print(f"swarm {args.command}: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
