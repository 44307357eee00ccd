"""The Zenoh side of a companion: publish own state, hear the others', presence, commands.

Key scheme (``<s>`` is the swarm name):

* ``swarm/<s>/state/<id>``: the :mod:`companion.bus.codec` state, every tick (vehicle id);
* ``swarm/<s>/alive/<id>``: liveliness token, present while the daemon runs (vehicle id);
* ``swarm/<s>/cmd`` and ``swarm/<s>/cmd/<id>``: operator command, JSON ``{"cmd": "start"}``;
* ``swarm/<s>/status/<id>``: JSON status: state, reason, last command received (vehicle id).

Pitfalls of zenoh-python 1.10 designed around (``../shared/reference/zenoh.md`` §6):
callbacks only copy bytes under a lock and return (a slow callback stalls the whole
session); states go through a large ring drained each tick, and the newest per key is kept
by :meth:`SwarmBus.take` (a ring of one would keep one sample per subscriber, not per key);
every handle is kept and undeclared before the session closes (no hang at exit);
the session is opened after any fork (the daemon never forks); a short lease makes a
silent peer disappear in seconds.
"""

from __future__ import annotations

import json
import threading
from collections import Counter
from typing import Any

import zenoh

from companion.config import ZenohConfig

MAX_COMMAND_BYTES = 1024


def zenoh_config(cfg: ZenohConfig) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(cfg.mode))
    c.insert_json5("listen/endpoints", json.dumps(cfg.listen))
    c.insert_json5("connect/endpoints", json.dumps(cfg.connect))
    c.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    c.insert_json5("transport/link/tx/lease", str(cfg.lease_ms))
    return c


def presence_change(sample: Any) -> tuple[int, bool] | None:
    """(vehicle id, present) of a liveliness sample on ``…/alive/<id>``; None for any other
    key."""
    tail = str(sample.key_expr).rsplit("/", 1)[-1]
    if not tail.isdigit():
        return None
    return int(tail), sample.kind != zenoh.SampleKind.DELETE


class SwarmBus:
    """One vehicle's Zenoh session and its declarations."""

    def __init__(self, cfg: ZenohConfig, swarm: str, vehicle: int) -> None:
        self.prefix = f"swarm/{swarm}"
        self.vehicle = vehicle
        self.counters: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._alive: set[int] = set()
        self._left: set[int] = set()
        self._commands: list[bytes] = []
        self.session = zenoh.open(zenoh_config(cfg))
        s = self.session
        self._pub = s.declare_publisher(
            f"{self.prefix}/state/{vehicle}", congestion_control=zenoh.CongestionControl.DROP,
            express=True, priority=zenoh.Priority.INTERACTIVE_HIGH,
        )  # fmt: skip
        self._status = s.declare_publisher(f"{self.prefix}/status/{vehicle}")
        self._subs = [
            s.declare_subscriber(f"{self.prefix}/cmd", self._on_command),
            s.declare_subscriber(f"{self.prefix}/cmd/{vehicle}", self._on_command),
            s.liveliness().declare_subscriber(
                f"{self.prefix}/alive/*", self._on_alive, history=True
            ),
        ]
        # States arrive at 20 Hz from every vehicle: a ring buffered in Zenoh (Rust) and drained
        # by the tick costs no Python thread wake-up per sample; a ring, unlike a FIFO, can
        # never block Zenoh's receive path, and the newest per key is what take() keeps.
        self._state_sub = s.declare_subscriber(
            f"{self.prefix}/state/*", zenoh.handlers.RingChannel(4096)
        )
        self._token = s.liveliness().declare_token(f"{self.prefix}/alive/{vehicle}")

    # Callbacks run on Zenoh's threads: copy and return.
    def _on_command(self, sample: Any) -> None:
        with self._lock:
            self._commands.append(sample.payload.to_bytes()[: MAX_COMMAND_BYTES + 1])

    def _on_alive(self, sample: Any) -> None:
        change = presence_change(sample)
        if change is None:
            return
        vid, present = change
        with self._lock:
            if present:
                self._alive.add(vid)
            else:
                self._alive.discard(vid)
                self._left.add(vid)

    def publish_state(self, payload: bytes) -> None:
        self._pub.put(payload)

    def publish_status(self, status: dict[str, Any]) -> None:
        self._status.put(json.dumps(status).encode())

    def take(self) -> tuple[dict[str, bytes], list[bytes], set[int], set[int]]:
        """Newest state per key since the last call, commands, who is alive, who left."""
        states: dict[str, bytes] = {}
        for _ in range(100_000):  # bounded drain
            sample = self._state_sub.try_recv()
            if sample is None:
                break
            states[str(sample.key_expr)] = sample.payload.to_bytes()
        self.counters["state_received"] += len(states)
        with self._lock:
            commands, self._commands = self._commands, []
            left, self._left = self._left, set()
            return states, commands, set(self._alive), left

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._state_sub.undeclare()
        self._token.undeclare()
        self._pub.undeclare()
        self._status.undeclare()
        self.session.close()
