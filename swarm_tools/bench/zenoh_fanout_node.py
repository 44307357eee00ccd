"""One worker process of :mod:`swarm_tools.bench.zenoh_fanout`: several simulated vehicles,
each its own Zenoh session made by the daemon's own config builder, publishing a 60-byte
state on its own state key every period at its own phase and draining every state it hears
from a ``RingChannel`` every half period (as :class:`companion.bus.zenoh_bus.SwarmBus`).

    python -m swarm_tools.bench.zenoh_fanout_node SPEC_JSON

Driven over stdin, one word a line: ``snap`` is answered on stdout with one JSON line (its
counters and its threads' CPU seconds, read from /proc); ``quit`` closes every session.
``ready`` is written once every session is open.
"""

from __future__ import annotations

import json
import logging
import os
import select
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from companion.bus.vocabulary import SwarmKeys
from companion.bus.zenoh_bus import STATE_RING, zenoh_config
from companion.config import ZenohConfig
from swarm_common.identities import vehicle_cn
from swarm_tools.bench.zenoh_threads import thread_seconds

PAYLOAD = bytes(60)


@dataclass
class Spec:
    """What a worker runs (the parent's JSON)."""

    swarm: str
    n: int  # vehicles in the whole swarm
    vehicles: list[int]  # this worker's
    topology: str  # peer | router
    port_base: int  # peer v listens on port_base + 1 + v; the router on port_base
    period: float = 0.1  # s between two states of a vehicle
    drain: float = 0.05  # s between two drains of a vehicle's ring
    security: dict[str, Any] = field(default_factory=lambda: {"mode": "plain"})


def zenoh_settings(spec: Spec, vehicle: int) -> ZenohConfig:
    """The daemon's ``zenoh`` section for ``vehicle``: the full mesh the fleet builds (listen
    on its own port, dial every vehicle before it) or a client of the one router."""
    host = "tls/localhost" if spec.security.get("mode") == "tls" else "tcp/127.0.0.1"
    if spec.topology == "router":
        return ZenohConfig.model_validate(
            {"mode": "client", "connect": [f"{host}:{spec.port_base}"], "security": spec.security}
        )
    return ZenohConfig.model_validate(
        {
            "mode": "peer",
            "listen": [f"{host}:{spec.port_base + 1 + vehicle}"],
            "connect": [f"{host}:{spec.port_base + 1 + j}" for j in range(vehicle)],
            "security": spec.security,
        }
    )


def schedule(spec: Spec) -> list[tuple[float, str, int]]:
    """One period's events, in time order: ``(offset s, "put" | "drain", index)``; vehicle
    ``v`` publishes at ``v / n`` of the period and drains at the same phase of each half."""
    events: list[tuple[float, str, int]] = []
    for i, v in enumerate(spec.vehicles):
        phase = v / spec.n
        events.append((phase * spec.period, "put", i))
        k = 0
        while k * spec.drain < spec.period - 1e-9:
            events.append((phase * spec.drain + k * spec.drain, "drain", i))
            k += 1
    return sorted(events)


class Vehicle:
    """One simulated vehicle: its session, its state publisher and its state ring."""

    def __init__(self, spec: Spec, vehicle: int) -> None:
        import zenoh

        keys = SwarmKeys(spec.swarm)
        self.own = keys.state(vehicle)
        self.session = zenoh.open(
            zenoh_config(zenoh_settings(spec, vehicle), vehicle_cn(vehicle), spec.swarm)
        )
        self.pub = self.session.declare_publisher(
            self.own, congestion_control=zenoh.CongestionControl.DROP,
            express=True, priority=zenoh.Priority.INTERACTIVE_HIGH,
        )  # fmt: skip
        self.ring = self.session.declare_subscriber(
            keys.every("state"), zenoh.handlers.RingChannel(STATE_RING)
        )
        self.heard: set[str] = set()
        self.received = 0

    def drain(self, learn: bool) -> None:
        """Take every sample in the ring; count those not our own (``learn``: note their
        keys too, until every other vehicle has been heard)."""
        own, ring = self.own, self.ring
        for _ in range(2 * STATE_RING):
            sample = ring.try_recv()
            if sample is None:
                break
            key = str(sample.key_expr)
            if key != own:
                self.received += 1
                if learn:
                    self.heard.add(key)

    def links(self) -> int:
        """The Zenoh sessions this one has a link to (peers and routers)."""
        info = self.session.info
        return len(list(info.peers_zid())) + len(list(info.routers_zid()))

    def close(self) -> None:
        try:
            self.ring.undeclare()
            self.pub.undeclare()
        finally:
            self.session.close()


def run(spec: Spec) -> None:
    vehicles = [Vehicle(spec, v) for v in spec.vehicles]
    print("ready", flush=True)
    events = schedule(spec)
    counts = {"published": 0, "drains": 0, "late": 0}
    put_s = drain_s = put_wall = 0.0
    learning, others = True, spec.n - 1
    stdin, pending = sys.stdin.fileno(), b""
    start, cycle = time.monotonic(), 0
    try:
        while True:
            for offset, kind, i in events:
                due = start + cycle * spec.period + offset
                while True:  # wait for the event, answering the parent meanwhile
                    wait = due - time.monotonic()
                    ready, _, _ = select.select([stdin], [], [], max(wait, 0.0))
                    if ready:
                        chunk = os.read(stdin, 4096)
                        if not chunk:
                            return
                        pending += chunk
                        while b"\n" in pending:
                            line, pending = pending.split(b"\n", 1)
                            if line.strip() == b"quit":
                                return
                            heard = min(len(v.heard) for v in vehicles)
                            snap = {
                                "t": time.monotonic(), "pid": os.getpid(),
                                "received": sum(v.received for v in vehicles),
                                **counts, "put_s": put_s, "drain_s": drain_s,
                                "put_wall_s": put_wall,
                                "links": [v.links() for v in vehicles],
                                "heard_min": others if not learning else heard,
                                "threads": thread_seconds(os.getpid()),
                            }  # fmt: skip
                            print(json.dumps(snap), flush=True)
                    if wait <= 0:
                        break
                if time.monotonic() - due > spec.drain:
                    counts["late"] += 1
                t0, w0 = time.thread_time(), time.monotonic()
                if kind == "put":
                    vehicles[i].pub.put(PAYLOAD)
                    counts["published"] += 1
                    put_s += time.thread_time() - t0
                    put_wall += time.monotonic() - w0
                else:
                    vehicles[i].drain(learning)
                    counts["drains"] += 1
                    drain_s += time.thread_time() - t0
            cycle += 1
            if learning and all(len(v.heard) >= others for v in vehicles):
                learning = False
    finally:
        for v in vehicles:
            v.close()


def main() -> None:
    logging.getLogger("companion").setLevel(logging.ERROR)  # plain: warned once per session
    run(Spec(**json.loads(sys.argv[1])))


if __name__ == "__main__":
    main()
