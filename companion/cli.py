"""``swarm companion --config FILE --vehicle-id N``: one vehicle's daemon."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import Any

from companion.bus.zenoh_threads import choose_threads
from companion.config import CompanionConfig
from swarm_common.config import cli_number, load_model, model_from_mapping
from swarm_common.fd_limit import describe, ensure, hard_file_limit
from swarm_common.logs import setup_logging
from swarm_common.tcp_linger import LingerGuard


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="YAML companion file (defaults built in)")
    p.add_argument(
        "--vehicle-id",
        type=cli_number(0, 243, integer=True),
        required=True,
        help="this vehicle's id in the swarm (0..243)",
    )
    p.add_argument(
        "--mavlink",
        help="autopilot URL, e.g. udpin:127.0.0.1:14540 (default: the config's "
        "autopilot.url with --config, else udpin:127.0.0.1:14540+id)",
    )
    p.add_argument(
        "--system-id", type=cli_number(1, 255, integer=True),
        help="the autopilot's MAVLink system id (default: the config's, else vehicle id + 1)",
    )  # fmt: skip
    p.add_argument(
        "--zenoh-listen", action="append", help="Zenoh endpoint to listen on (repeatable)"
    )
    p.add_argument(
        "--zenoh-connect", action="append", help="Zenoh endpoint to connect to (repeatable)"
    )
    p.add_argument("--auto-start", action="store_true", help="climb and form without a 'start'")
    p.add_argument("--tick-log", help="JSON lines, one record per tick")
    p.add_argument("--tlog", help="MAVLink telemetry log of the autopilot link")
    p.add_argument("--keys", help="Zenoh mutual TLS with the keys `swarm keys` made here")
    p.add_argument(
        "--vehicles", type=cli_number(1, 244, integer=True),
        help="with --keys: vehicles 0..N-1 belong to the swarm",
    )  # fmt: skip


def config_from_args(args: argparse.Namespace) -> CompanionConfig:
    cfg = load_model(args.config, CompanionConfig) if args.config else CompanionConfig()
    data: dict[str, Any] = cfg.model_dump()
    data["autopilot"]["url"] = args.mavlink or (
        cfg.autopilot.url if args.config else f"udpin:127.0.0.1:{14540 + args.vehicle_id}"
    )
    if args.system_id is not None:
        data["autopilot"]["system_id"] = args.system_id
    if args.zenoh_listen:
        data["zenoh"]["listen"] = args.zenoh_listen
    if args.zenoh_connect:
        data["zenoh"]["connect"] = args.zenoh_connect
    if args.auto_start:
        data["auto_start"] = True
    if args.tick_log:
        data["tick_log"] = args.tick_log
    if args.tlog:
        data["autopilot"]["tlog"] = args.tlog
    if args.keys:
        security = {**data["zenoh"]["security"], "mode": "tls", "keys": args.keys}
        if args.vehicles:
            security["roster"] = list(range(args.vehicles))
        data["zenoh"]["security"] = security
    return model_from_mapping(data, CompanionConfig, "command line")


def daemon_process() -> None:
    """What a companion process needs of its OS before anything opens.

    SIGHUP is ignored: a daemon started from a terminal (over ssh, say) flies on when that
    terminal goes; by default the signal would end it at once, without leaving its vehicle
    holding (SIGTERM and Ctrl-C stop it, holding). Zenoh's TCP links do not linger on close
    (:mod:`swarm_common.tcp_linger`): a link to a host that vanished would otherwise stall a
    Zenoh receive thread for 10 s when it is dropped, after a partition or while the session
    is re-opened."""
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    LingerGuard().start()


FDS_NEEDED = 256  # open files a companion may hold: its links, Zenoh's (45 seen with 9 peers)


def main(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)  # a bad file fails here, before anything is imported or opened
    if (short := ensure(FDS_NEEDED)) is not None:  # before Zenoh, which panics when short
        print(f"swarm companion: cannot start vehicle {args.vehicle_id}: {short}", file=sys.stderr)
        return 2
    choose_threads(cfg.zenoh.threads)  # before Zenoh's runtimes start
    import zenoh

    from companion.runtime import build_companion

    setup_logging(args, cfg.log_level)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):  # before anything opens: Ctrl-C always works
        signal.signal(sig, lambda *_: stop.set())
    daemon_process()
    try:
        companion = build_companion(cfg, args.vehicle_id)
    except (OSError, ValueError, zenoh.ZError) as err:  # ZError: Zenoh's (a port, the fd limit)
        print(f"swarm companion: cannot start vehicle {args.vehicle_id}: {describe(err)}",
              file=sys.stderr)  # fmt: skip
        return 2
    companion.run(stop)
    return 0


def add_packed_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config", required=True, help="YAML companion file per vehicle, '{id}' in its path"
    )
    p.add_argument(
        "--vehicle-id", type=cli_number(0, 243, integer=True), action="append", required=True,
        help="a vehicle this process hosts (repeatable)",
    )  # fmt: skip


def packed_main(args: argparse.Namespace) -> int:
    """``swarm packed``: the companions of several vehicles in one process (rehearsals)."""
    ids: list[int] = list(dict.fromkeys(args.vehicle_id))
    members = [(load_model(args.config.replace("{id}", str(v)), CompanionConfig), v) for v in ids]
    if (short := ensure(FDS_NEEDED)) is not None:  # the floor for the process
        print(f"swarm packed: cannot start vehicles {ids}: {short}", file=sys.stderr)
        return 2
    # Each member holds its own links (about 45 descriptors with 9 peers): the floor for
    # each as far as the hard limit allows, so a rehearsal's members do not all sit near the
    # limit and hold (companion/fd_watch.py counts the whole process).
    ensure(min(FDS_NEEDED * len(ids), hard_file_limit()))
    choose_threads(members[0][0].zenoh.threads)  # one process: one set of Zenoh runtimes
    import zenoh

    from companion.packed import build_all, run_all
    from companion.runtime import build_companion

    setup_logging(args, members[0][0].log_level)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    daemon_process()
    try:
        companions = build_all(members, build_companion)
    except (OSError, ValueError, zenoh.ZError) as err:
        print(f"swarm packed: cannot start vehicles {ids}: {describe(err)}", file=sys.stderr)
        return 2
    run_all(companions, stop)
    return 0
