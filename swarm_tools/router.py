"""``swarm router --listen tcp/HOST:PORT``: a Zenoh router (a zenoh-python session in router
mode; no separate ``zenohd`` binary is needed). Companions in client mode meet through it.

Several routers form a mesh: each lists the others with ``--connect`` and is told how many
there are (``--routers K``: routers 0..K-1 may route the swarm's keys through it, in tls
mode); a client that knows every router's endpoint moves to another when its own is lost.
Its links do not linger on close (``--linger-guard-ms``, swarm_common.tcp_linger): a link to
a lost host would otherwise block one of its Zenoh RX threads 10 s.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

import zenoh

from companion.bus.security import SecurityConfigError, ZenohSecurity, secure
from swarm_common.config import cli_number
from swarm_common.identities import router_cn
from swarm_common.tcp_linger import LingerGuard
from swarm_tools.security_args import security_arguments, security_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", action="append", required=True, help="endpoint (repeatable)")
    p.add_argument("--connect", action="append", default=[], help="other routers (repeatable)")
    p.add_argument("--swarm", default="alpha", help="the swarm whose rules the router holds")
    security_arguments(p, roster=True)
    p.add_argument("--router-id", type=int, default=0, help="this router's id (CN router<k>)")
    p.add_argument(
        "--routers", type=cli_number(1, 7, integer=True), default=1,
        help="routers 0..K-1 of the mesh (their CNs are allowed to route)",
    )  # fmt: skip
    p.add_argument(
        "--lease-ms", type=cli_number(500, 60000, integer=True), default=10000,
        help="a lost router is noticed by its clients and the other routers after this",
    )  # fmt: skip
    p.add_argument(
        "--open-timeout-ms", type=cli_number(500, 60000, integer=True), default=10000,
        help="a router that does not answer is given up after this (then dialled again)",
    )  # fmt: skip
    p.add_argument(
        "--linger-guard-ms", type=cli_number(0, 5000, integer=True), default=200,
        help="turn Zenoh's 10 s SO_LINGER off on new links this often (0: keep it); a link "
        "to a lost host then closes at once instead of blocking a Zenoh thread 10 s",
    )  # fmt: skip


def router_config(
    listen: list[str], connect: list[str], sec: ZenohSecurity, swarm: str, router: int = 0,
    lease_ms: int = 10000, open_timeout_ms: int = 10000,
) -> zenoh.Config:  # fmt: skip
    """A router's config; in tls mode it holds the swarm's rules for its clients. Its
    ``lease_ms`` is what its clients wait before they give it up and move on; its
    ``open_timeout_ms`` bounds a dial to another router (a lost one answers nothing)."""
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(connect))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/link/tx/lease", str(lease_ms))
    c.insert_json5("transport/unicast/open_timeout", str(open_timeout_ms))
    if not secure(c, sec, router_cn(router), swarm):
        print("router: Zenoh security is OFF (--insecure)", file=sys.stderr, flush=True)
    return c


def main(args: argparse.Namespace) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    sec = security_from_args(args)
    if sec.mode == "tls":
        ids = sorted({*range(args.routers), args.router_id})
        sec = sec.model_copy(update={"routers": ids})
    try:
        cfg = router_config(
            args.listen,
            args.connect,
            sec,
            args.swarm,
            args.router_id,
            args.lease_ms,
            args.open_timeout_ms,
        )
    except SecurityConfigError as err:
        print(f"swarm router: {err}", file=sys.stderr)
        return 2
    guard = LingerGuard(args.linger_guard_ms / 1000).start() if args.linger_guard_ms else None
    session = zenoh.open(cfg)
    try:
        print(f"router: listening on {', '.join(args.listen)}", flush=True)
        stop.wait()
    finally:
        session.close()
        if guard is not None:
            guard.stop()
    print("router: stopped", flush=True)
    return 0
