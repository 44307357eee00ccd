"""The ``swarm`` command: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from swarm_common.config import ConfigError


def _formation(args: argparse.Namespace) -> int:
    from swarm_common.config import load_model, model_from_mapping
    from swarm_tools.formation_sim.config import FormationSimConfig
    from swarm_tools.formation_sim.runner import run_experiment

    cfg = load_model(args.config, FormationSimConfig)
    overrides: dict[str, object] = {}
    for key in ("mode", "seeds", "n"):
        if getattr(args, key) is not None:
            overrides[key] = getattr(args, key)
    if overrides:
        cfg = model_from_mapping(
            {**cfg.model_dump(), **overrides}, FormationSimConfig, "command line"
        )
    out = Path(args.out)
    result = run_experiment(cfg, out, plot=not args.no_plots)
    formed = [m["aggregate"]["formed_fraction"] for m in result["missions"].values()]
    print(f"wrote {out / 'metrics.json'}; formed fraction per mission: {formed}")
    return 0 if all(f == 1.0 for f in formed) else 1


def _sim(args: argparse.Namespace) -> int:
    from sim_bridge.cli import main

    return main(args)


def _companion(args: argparse.Namespace) -> int:
    from companion.cli import main

    return main(args)


def _warmup(args: argparse.Namespace) -> int:
    from companion.config import CompanionConfig
    from companion.law import jit
    from companion.warmup import warm_up
    from swarm_common.config import load_model

    cfg = load_model(args.config, CompanionConfig) if args.config else CompanionConfig()
    seconds = warm_up(cfg)
    print(f"swarm warmup: compiled kernels ready in {seconds:.1f} s ({jit.cache_dir()})")
    return 0


def _cmd(args: argparse.Namespace) -> int:
    from swarm_tools.operator import main

    return main(args)


def _fleet(args: argparse.Namespace) -> int:
    from swarm_tools.fleet.cli import main

    return main(args)


def _report(args: argparse.Namespace) -> int:
    from swarm_tools.fleet.report import main

    return main(args.recording, args.out, not args.no_animation)


def _router(args: argparse.Namespace) -> int:
    from swarm_tools.router import main

    return main(args)


def _monitor(args: argparse.Namespace) -> int:
    from swarm_tools.monitor import main

    return main(args)


def _keys(args: argparse.Namespace) -> int:
    from swarm_tools.keys import main

    return main(args)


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
    f = sub.add_parser("formation", help="offline swarm simulator of the control law")
    f.add_argument("--config", required=True, help="YAML experiment file")
    f.add_argument("--mode", choices=["paper", "distributed"], help="override the law mode")
    f.add_argument("--seeds", type=int, help="number of seeded starts")
    f.add_argument("--n", type=int, help="number of vehicles")
    f.add_argument("--out", required=True, help="output folder (metrics.json, PNG plots)")
    f.add_argument("--no-plots", action="store_true", help="metrics only")
    f.set_defaults(func=_formation)

    from sim_bridge.cli import add_arguments

    s = sub.add_parser("sim", help="simulated MAVLink autopilots (PX4 or ArduPilot), a fleet")
    add_arguments(s)
    s.set_defaults(func=_sim)

    from companion.cli import add_arguments as companion_arguments

    c = sub.add_parser("companion", help="one vehicle's companion daemon (MAVLink + Zenoh)")
    companion_arguments(c)
    c.set_defaults(func=_companion)

    w = sub.add_parser("warmup", help="compile the companion's kernels into the disk cache")
    w.add_argument("--config", help="YAML companion file (defaults built in)")
    w.set_defaults(func=_warmup)

    from swarm_tools.operator import add_arguments as cmd_arguments

    o = sub.add_parser("cmd", help="send an operator command to the swarm over Zenoh")
    cmd_arguments(o)
    o.set_defaults(func=_cmd)

    from swarm_tools.fleet.cli import add_arguments as fleet_arguments

    fl = sub.add_parser("fleet", help="fly a simulated fleet: simulator + companions + report")
    fleet_arguments(fl)
    fl.set_defaults(func=_fleet)

    r = sub.add_parser("report", help="metrics, plots and an animation of a recorded flight")
    r.add_argument("recording", help="recording folder (states.csv, events.csv, meta.json)")
    r.add_argument("--out", required=True, help="report folder")
    r.add_argument("--no-animation", action="store_true", help="skip the GIF")
    r.set_defaults(func=_report)

    from swarm_tools.monitor import add_arguments as monitor_arguments

    m = sub.add_parser("monitor", help="live view of the swarm over Zenoh")
    monitor_arguments(m)
    m.set_defaults(func=_monitor)

    from swarm_tools.router import add_arguments as router_arguments

    z = sub.add_parser("router", help="a Zenoh router for companions in client mode")
    router_arguments(z)
    z.set_defaults(func=_router)

    from swarm_tools.keys import add_arguments as keys_arguments

    k = sub.add_parser("keys", help="the swarm CA, certificates and MAVLink signing keys")
    keys_arguments(k)
    k.set_defaults(func=_keys)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``swarm``; a config error prints its file, key and expectation, exit status 2."""
    args = _parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ConfigError as err:
        print(f"swarm {args.command}: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
