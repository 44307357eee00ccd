"""``swarm router --listen tcp/HOST:PORT``: a Zenoh router (a zenoh-python session in router
mode; no separate ``zenohd`` binary is needed). Companions in client mode meet through it.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading

import zenoh


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", action="append", required=True, help="endpoint (repeatable)")
    p.add_argument("--connect", action="append", default=[], help="other routers (repeatable)")


def router_config(listen: list[str], connect: list[str]) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(connect))
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


def main(args: argparse.Namespace) -> int:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    session = zenoh.open(router_config(args.listen, args.connect))
    try:
        print(f"router: listening on {', '.join(args.listen)}", flush=True)
        stop.wait()
    finally:
        session.close()
    print("router: stopped", flush=True)
    return 0
