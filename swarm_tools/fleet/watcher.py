"""An operator station's view of the swarm over Zenoh: who is alive, states, statuses.

Used by the recorder, the launcher's progress line, ``swarm monitor`` and ``swarm cmd``.
Like the companion's bus, callbacks only copy bytes under a lock; states go through a
ring drained by :meth:`SwarmWatcher.poll` (never a slow callback on Zenoh's thread).
"""

from __future__ import annotations

import json
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any, Literal

import zenoh

from companion.bus import codec
from companion.bus.codec import PayloadError, StateMsg
from companion.bus.zenoh_bus import presence_change, zenoh_config
from companion.config import ZenohConfig


@dataclass(frozen=True)
class Heard:
    """One state as received: the message and the watcher's monotonic receive time."""

    msg: StateMsg
    received: float


class SwarmWatcher:
    """Subscribes to ``swarm/<swarm>/{state,status,alive}/*``; sends operator commands."""

    def __init__(
        self, swarm: str, connect: list[str], mode: Literal["peer", "client"] = "peer"
    ) -> None:
        self.prefix = f"swarm/{swarm}"
        self.counters: Counter[str] = Counter()
        self.latest: dict[int, Heard] = {}
        self._lock = threading.Lock()
        self._status: dict[int, dict[str, Any]] = {}
        self._alive: set[int] = set()
        self.session = zenoh.open(zenoh_config(ZenohConfig(mode=mode, connect=connect)))
        s = self.session
        self._states = s.declare_subscriber(
            f"{self.prefix}/state/*", zenoh.handlers.RingChannel(65536)
        )
        self._subs = [
            s.declare_subscriber(f"{self.prefix}/status/*", self._on_status),
            s.liveliness().declare_subscriber(
                f"{self.prefix}/alive/*", self._on_alive, history=True
            ),
        ]

    def _on_status(self, sample: Any) -> None:
        try:
            status = json.loads(sample.payload.to_bytes())
            vid = int(status["vehicle"])
        except (ValueError, KeyError, TypeError):
            return
        with self._lock:
            self._status[vid] = status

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

    def poll(self) -> list[Heard]:
        """Every valid state received since the last call, in arrival order."""
        now = time.monotonic()
        out: list[Heard] = []
        for _ in range(1_000_000):  # bounded drain
            sample = self._states.try_recv()
            if sample is None:
                break
            vid = codec.vehicle_from_key(str(sample.key_expr))
            try:
                msg = codec.decode(sample.payload.to_bytes(), vid)
            except PayloadError as err:
                self.counters[f"reject_{err.reason}"] += 1
                continue
            heard = Heard(msg, now)
            self.latest[msg.vehicle] = heard
            out.append(heard)
        return out

    @property
    def alive(self) -> set[int]:
        with self._lock:
            return set(self._alive)

    @property
    def status(self) -> dict[int, dict[str, Any]]:
        with self._lock:
            return dict(self._status)

    def send(self, command: str, vehicle: int | None = None) -> str:
        """Publish an operator command; returns its id (echoed in acknowledging statuses)."""
        cmd_id = f"{time.time_ns():x}"
        key = f"{self.prefix}/cmd" + (f"/{vehicle}" if vehicle is not None else "")
        self.session.put(key, json.dumps({"cmd": command, "id": cmd_id}).encode())
        return cmd_id

    def acknowledged(self, cmd_id: str) -> set[int]:
        return {v for v, st in self.status.items() if st.get("last_command_id") == cmd_id}

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._states.undeclare()
        self.session.close()

    def __enter__(self) -> SwarmWatcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
