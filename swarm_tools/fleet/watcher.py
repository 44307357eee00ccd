"""An operator station's view of the swarm over Zenoh: who is alive, states, statuses and
the obstacles the vehicles sensed (:class:`~swarm_tools.fleet.sensed.SensedLedger`).

Used by the recorder, the launcher's progress line, ``swarm monitor`` and ``swarm cmd``.
Keys and formats are those of :mod:`companion.bus.vocabulary`. Like the companion's bus,
callbacks only parse small payloads under a lock; states go through a ring drained by
:meth:`SwarmWatcher.poll` (never a slow callback on Zenoh's thread).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal

import zenoh

from companion.bus import codec
from companion.bus.codec import PayloadError, StateMsg
from companion.bus.security import ZenohSecurity, own_common_name
from companion.bus.sensed_codec import decode_sensed
from companion.bus.vocabulary import FormatError, Status, SwarmKeys, encode_command
from companion.bus.zenoh_bus import zenoh_config
from companion.config import ZenohConfig
from companion.mission.states import Command
from swarm_tools.fleet.sensed import Learnt, SensedLedger, SensedObstacle


@dataclass(frozen=True)
class Heard:
    """One state as received: the message and the watcher's monotonic receive time."""

    msg: StateMsg
    received: float


COMMAND_TTL = 10.0  # s an operator command may be obeyed after it was sent
KEEP_SENT = 16  # commands a watcher can still repeat
# How long before a command is said again to those who have not acknowledged it: four of a
# companion's status periods, so that one that obeyed is seldom told twice.
REPEAT_S = 2.0


class SwarmWatcher:
    """Subscribes to ``swarm/<swarm>/{state,status,sensed,alive}/*``; sends operator
    commands."""

    def __init__(
        self,
        swarm: str,
        connect: list[str],
        mode: Literal["peer", "client"] = "peer",
        security: ZenohSecurity | None = None,
        operator: str = "",
    ) -> None:
        """``security``: the swarm's (None: plain, warned); the watcher speaks as the operator
        identity ``operator`` (``operator`` or ``operator-<name>``)."""
        self.keys = keys = SwarmKeys(swarm)
        self.counters: Counter[str] = Counter()  # written under the lock
        self.latest: dict[int, Heard] = {}
        self._lock = threading.Lock()
        self._status: dict[int, Status] = {}
        self._alive: set[int] = set()
        self._sensed = SensedLedger()
        self._sent: dict[str, bytes] = {}  # command id → its bytes, the newest few
        sec = security or ZenohSecurity(mode="plain")
        self.roster = frozenset(sec.roster)  # the vehicles the swarm's keys name (may be empty)
        # gossip on: one member's endpoint is enough, the rest are dialed from its gossip
        # (only this side dials: the companions do not dial peers they hear of)
        zcfg = ZenohConfig(mode=mode, connect=connect, gossip="on", security=sec)
        self.session = zenoh.open(zenoh_config(zcfg, own_common_name("operator", operator), swarm))
        s = self.session
        self._states = s.declare_subscriber(keys.every("state"), zenoh.handlers.RingChannel(65536))
        self._subs = [
            s.declare_subscriber(keys.every("status"), self._on_status),
            s.declare_subscriber(keys.every("sensed"), self._on_sensed),
            s.liveliness().declare_subscriber(keys.every("alive"), self._on_alive, history=True),
        ]

    def _on_status(self, sample: Any) -> None:
        vid = self.keys.vehicle_in(str(sample.key_expr), "status")
        try:
            status = Status.from_json(sample.payload.to_bytes())
            reason = "status_key" if vid is None or status.vehicle != vid else None
        except FormatError as err:
            reason = f"status_{err.reason}"
        with self._lock:
            if reason is not None:
                self.counters[f"reject_{reason}"] += 1
            else:
                self._status[status.vehicle] = status

    def _on_sensed(self, sample: Any) -> None:
        vid = self.keys.vehicle_in(str(sample.key_expr), "sensed")
        try:
            if vid is None:
                raise PayloadError("key")
            items = decode_sensed(sample.payload.to_bytes(), vid)
        except PayloadError as err:
            with self._lock:
                self.counters[f"reject_sensed_{err.reason}"] += 1
            return
        now = time.monotonic()
        with self._lock:
            self._sensed.heard(vid, items, now)

    def _on_alive(self, sample: Any) -> None:
        change = self.keys.presence(sample)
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
            vid = self.keys.vehicle_in(str(sample.key_expr), "state")
            try:
                if vid is None:
                    raise PayloadError("key")
                msg = codec.decode(sample.payload.to_bytes(), vid)
            except PayloadError as err:
                with self._lock:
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
    def statuses(self) -> dict[int, Status]:
        """The newest valid status of each vehicle heard."""
        with self._lock:
            return dict(self._status)

    @property
    def sensed(self) -> list[SensedObstacle]:
        """Every sensed obstacle the vehicles shared, by id."""
        with self._lock:
            return self._sensed.obstacles()

    def sensed_learnt(self) -> list[Learnt]:
        """Each vehicle's first share of each obstacle since the last call."""
        with self._lock:
            return self._sensed.drain()

    @property
    def status(self) -> dict[int, dict[str, Any]]:
        """:attr:`statuses` in their JSON form (for the progress line, which reads it so)."""
        return {v: st.to_dict() for v, st in self.statuses.items()}

    def send(self, command: Command | str, vehicle: int | None = None) -> str:
        """Publish an operator command; returns its id (echoed in acknowledging statuses).
        Raises ValueError for a command that is not one of :class:`Command`'s."""
        cmd_id = f"{time.time_ns():x}"
        payload = encode_command(Command(command), cmd_id, time.time() + COMMAND_TTL)
        with self._lock:
            self._sent[cmd_id] = payload
            while len(self._sent) > KEEP_SENT:
                del self._sent[next(iter(self._sent))]
        self.session.put(self.keys.cmd(vehicle), payload)
        return cmd_id

    def repeat(self, cmd_id: str, vehicles: Iterable[int]) -> None:
        """Say command ``cmd_id`` again, the same bytes, to each of ``vehicles`` alone. One
        that missed it (heard only after it was sent, or the sample lost) obeys it; one that
        obeyed it already refuses it as a replay and goes on acknowledging it. Raises KeyError
        for an id this watcher did not send (or sent too long ago)."""
        with self._lock:
            payload = self._sent[cmd_id]
        for vid in vehicles:
            self.session.put(self.keys.cmd(vid), payload)

    def acknowledged(self, cmd_id: str) -> set[int]:
        return {v for v, st in self.statuses.items() if st.last_command_id == cmd_id}

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._states.undeclare()
        self.session.close()

    def __enter__(self) -> SwarmWatcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
