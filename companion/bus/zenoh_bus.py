"""The Zenoh side of a companion: publish own state, hear the others', presence, commands.

Key scheme (``<s>`` is the swarm name):

* ``swarm/<s>/state/<id>``: the :mod:`companion.bus.codec` state, every tick (vehicle id);
* ``swarm/<s>/alive/<id>``: liveliness token, present while the daemon runs (vehicle id);
* ``swarm/<s>/cmd`` and ``swarm/<s>/cmd/<id>``: operator command, JSON ``{"cmd": "start"}``;
* ``swarm/<s>/status/<id>``: JSON status: state, reason, last command received (vehicle id).

Pitfalls of zenoh-python 1.10 designed around (``../shared/reference/zenoh.md`` §6):
callbacks only copy bytes into a dict under a lock and return (a slow callback stalls the
whole session); the newest sample is kept per key by that dict, not by a per-subscriber
ring; every handle is kept and undeclared before the session closes (no hang at exit);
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


class SwarmBus:
    """One vehicle's Zenoh session and its declarations."""

    def __init__(self, cfg: ZenohConfig, swarm: str, vehicle: int) -> None:
        self.prefix = f"swarm/{swarm}"
        self.vehicle = vehicle
        self.counters: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._states: dict[str, bytes] = {}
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
            s.declare_subscriber(f"{self.prefix}/state/*", self._on_state),
            s.declare_subscriber(f"{self.prefix}/cmd", self._on_command),
            s.declare_subscriber(f"{self.prefix}/cmd/{vehicle}", self._on_command),
            s.liveliness().declare_subscriber(
                f"{self.prefix}/alive/*", self._on_alive, history=True
            ),
        ]
        self._token = s.liveliness().declare_token(f"{self.prefix}/alive/{vehicle}")

    # Callbacks run on Zenoh's threads: copy and return.
    def _on_state(self, sample: Any) -> None:
        with self._lock:
            self._states[str(sample.key_expr)] = sample.payload.to_bytes()
            self.counters["state_received"] += 1

    def _on_command(self, sample: Any) -> None:
        with self._lock:
            self._commands.append(sample.payload.to_bytes()[: MAX_COMMAND_BYTES + 1])

    def _on_alive(self, sample: Any) -> None:
        tail = str(sample.key_expr).rsplit("/", 1)[-1]
        if not tail.isdigit():
            return
        vid = int(tail)
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._alive.discard(vid)
                self._left.add(vid)
            else:
                self._alive.add(vid)

    def publish_state(self, payload: bytes) -> None:
        self._pub.put(payload)

    def publish_status(self, status: dict[str, Any]) -> None:
        self._status.put(json.dumps(status).encode())

    def take(self) -> tuple[dict[str, bytes], list[bytes], set[int], set[int]]:
        """Newest state per key since the last call, commands, who is alive, who left."""
        with self._lock:
            states, self._states = self._states, {}
            commands, self._commands = self._commands, []
            left, self._left = self._left, set()
            return states, commands, set(self._alive), left

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._token.undeclare()
        self._pub.undeclare()
        self._status.undeclare()
        self.session.close()
