"""One bare Zenoh session of :mod:`swarm_tools.bench.zenoh_heal`, run on its own bed host.

The session is built by the companion's own :func:`companion.bus.zenoh_bus.zenoh_config`
(mutual TLS and access control as ``vehicle<i>``), publishes on its state key at 20 Hz as the
bus does (DROP, express, ``INTERACTIVE_HIGH``), holds its presence token and hears every state
and token. Ten times a second it prints one JSON line: when it last heard each sender, when
each sender was last heard again after a silence of more than ``GAP`` s (``resumed``), the
senders whose token it holds (``alive``) and the Zenoh ids of its open transports
(``peers``). The first line also has its own Zenoh id. It stops when its stdin closes.

    python -m swarm_tools.bench.zenoh_heal_node --vehicle I --vehicles N --keys DIR
        --gossip off|on|routers --listen EP --connect EP ...
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any

import zenoh

from companion.bus.security import ZenohSecurity
from companion.bus.vocabulary import SwarmKeys
from companion.bus.zenoh_bus import zenoh_config
from companion.config import ZenohConfig
from swarm_common.identities import vehicle_cn

SWARM = "heal"
RATE_HZ = 20.0
REPORT_S = 0.1
GAP = 0.5  # s of silence after which a sample counts as a resume


class Hearing:
    """What the session heard, updated by Zenoh's callbacks (copy under a lock, return)."""

    def __init__(self, keys: SwarmKeys) -> None:
        self.keys = keys
        self.lock = threading.Lock()
        self.last: dict[int, float] = {}
        self.resumed: dict[int, float] = {}
        self.alive: set[int] = set()

    def on_state(self, sample: Any) -> None:
        vid = self.keys.vehicle_in(str(sample.key_expr), "state")
        if vid is None:
            return
        now = time.time()
        with self.lock:
            before = self.last.get(vid)
            if before is None or now - before > GAP:
                self.resumed[vid] = now
            self.last[vid] = now

    def on_alive(self, sample: Any) -> None:
        change = self.keys.presence(sample)
        if change is None:
            return
        vid, present = change
        with self.lock:
            (self.alive.add if present else self.alive.discard)(vid)

    def report(self, peers: list[str]) -> dict[str, Any]:
        with self.lock:
            return {
                "t": time.time(), "last": dict(self.last), "resumed": dict(self.resumed),
                "alive": sorted(self.alive), "peers": peers,
            }  # fmt: skip


def _stdin_closed(stop: threading.Event) -> None:
    sys.stdin.read()
    stop.set()


def run(args: argparse.Namespace) -> None:
    sec = ZenohSecurity(mode="tls", keys=args.keys, roster=list(range(args.vehicles)))
    cfg = ZenohConfig(listen=[args.listen], connect=args.connect, gossip=args.gossip, security=sec)
    keys = SwarmKeys(SWARM)
    hearing = Hearing(keys)
    session = zenoh.open(zenoh_config(cfg, vehicle_cn(args.vehicle), SWARM))
    handles: list[Any] = []
    try:
        pub = session.declare_publisher(
            keys.state(args.vehicle), congestion_control=zenoh.CongestionControl.DROP,
            express=True, priority=zenoh.Priority.INTERACTIVE_HIGH,
        )  # fmt: skip
        handles += [
            pub,
            session.declare_subscriber(keys.every("state"), hearing.on_state),
            session.liveliness().declare_subscriber(
                keys.every("alive"), hearing.on_alive, history=True
            ),
            session.liveliness().declare_token(keys.alive(args.vehicle)),
        ]
        stop = threading.Event()
        threading.Thread(target=_stdin_closed, args=(stop,), daemon=True).start()
        first: dict[str, Any] = {"zid": str(session.zid())}
        seq, next_put, next_report = 0, time.monotonic(), time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            if now >= next_put:
                seq += 1
                pub.put(seq.to_bytes(8, "little") + bytes(92))
                next_put += 1.0 / RATE_HZ
            if now >= next_report:
                peers = [str(z) for z in session.info.peers_zid()]
                line = {**first, **hearing.report(peers)}
                first = {}
                print(json.dumps(line), flush=True)
                next_report += REPORT_S
            stop.wait(max(0.0, min(next_put, next_report) - time.monotonic()))
    finally:
        for h in reversed(handles):
            h.undeclare()
        session.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicle", type=int, required=True)
    p.add_argument("--vehicles", type=int, required=True)
    p.add_argument("--keys", required=True)
    p.add_argument("--gossip", choices=["off", "on", "routers"], required=True)
    p.add_argument("--listen", required=True)
    p.add_argument("--connect", nargs="*", default=[])
    run(p.parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
