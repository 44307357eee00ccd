"""The Zenoh side of a companion: publish own state and status, hear the others' states,
presence and operator commands, all decoded into one :class:`~companion.bus.interface.Inbox`
per tick. Keys and formats are those of :mod:`companion.bus.vocabulary`.

Pitfalls of zenoh-python 1.10 designed around (``../shared/reference/zenoh.md`` §6):
callbacks only copy bytes under a lock and return (a slow callback stalls the whole
session); states go into Zenoh's own bounded ring (``RingChannel``: no Python per sample)
drained at each tick (:meth:`SwarmBus.take`, the newest valid one per key kept) and at each
look between ticks (:meth:`SwarmBus.poll_states`); a sender publishes a state that may be
urgent to a neighbour on its ``urgent`` key too (:meth:`SwarmBus.publish_state`), and only
those reach a Python callback, on Zenoh's network thread (``indirect=False``: no Python
thread), which keeps a copy and, for the first after a drain, writes one byte to a pipe
(:meth:`SwarmBus.wake_fd`), so the daemon sleeps in ``select`` between ticks and wakes only
for such a state;
every handle is kept and undeclared before the session closes (no hang at exit), and
:meth:`SwarmBus.reopen` does the same before it opens a new session (on its own thread);
the session is opened after any fork (the daemon never forks); a short lease makes a
silent peer disappear in seconds.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from companion.bus import codec
from companion.bus.codec import PayloadError, StateMsg, sender_sequence
from companion.bus.drain_clock import arrival_bound, max_drain_gap
from companion.bus.interface import Inbox, OperatorCommand
from companion.bus.overtaken import Overtaken
from companion.bus.security import secure
from companion.bus.sensed_codec import MAX_SENSED_BYTES, encode_sensed
from companion.bus.sensed_inbox import SensedInbox
from companion.bus.seq_gaps import SequenceGaps
from companion.bus.vocabulary import (
    MAX_COMMAND_BYTES,
    FormatError,
    Status,
    SwarmKeys,
    decode_command,
)
from companion.config import Gossip, ZenohConfig
from companion.mission.sensing import Sensed
from swarm_common.identities import vehicle_cn

log = logging.getLogger("companion")

STATE_RING = 4096  # samples buffered between two drains (the oldest go first)
URGENT_RING = 256  # urgent copies kept between two drains (the oldest go first)
MAX_STATES_PER_TAKE = 256  # senders decoded per take; more are counted, not decoded
MAX_DECODES_PER_TAKE = 2048  # state payloads decoded per take, newest first per sender
_OVERSIZE = bytes(codec.MAX_PAYLOAD + 1)  # stands for a payload too long to be copied
MAX_COMMANDS_PER_TAKE = 16  # commands kept between two takes; more are counted, not kept
_OVERSIZE_COMMAND = bytes(MAX_COMMAND_BYTES + 1)  # stands for a command too long to be copied
MAX_KEY_IDS = 1024  # state keys whose vehicle id is remembered (parsed once)
MAX_PRESENCE = 512  # vehicles tracked as alive (or as left) at once; more are counted, not kept
REOPEN_RETRY, MAX_REOPEN_RETRY = 1.0, 30.0  # s between attempts to open a new session
CLOSE_WAIT = 5.0  # s close() waits for a re-open under way


def gossip_entries(gossip: Gossip) -> dict[str, Any]:
    """The ``scouting/gossip`` keys of the ``zenoh.gossip`` setting. ``on`` is Zenoh 1.10's
    default (gossip on, every peer learnt of is dialed, ``always``: a pair's two ends may both
    dial, the mutual dialing of eclipse-zenoh/zenoh#2806); ``routers`` gossips but dials only
    routers learnt of; ``off`` dials nothing but ``connect`` (and multicast, if on)."""
    if gossip == "off":
        return {"scouting/gossip/enabled": False}
    entries: dict[str, Any] = {"scouting/gossip/enabled": True}
    if gossip == "routers":
        entries["scouting/gossip/autoconnect"] = {"router": [], "peer": ["router"]}
    return entries


def zenoh_config(cfg: ZenohConfig, common_name: str, swarm: str) -> zenoh.Config:
    """The session's config as node ``common_name`` of ``swarm``: mutual TLS and access
    control unless ``security.mode`` is plain (then a warning says so, once per session).
    Raises :class:`~companion.bus.security.SecurityConfigError` for settings that cannot
    work (no keys, a missing file, a non-TCP endpoint)."""
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(cfg.mode))
    c.insert_json5("listen/endpoints", json.dumps(cfg.listen))
    c.insert_json5("connect/endpoints", json.dumps(cfg.connect))
    c.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    c.insert_json5("transport/link/tx/lease", str(cfg.lease_ms))
    c.insert_json5("transport/unicast/open_timeout", str(cfg.open_timeout_ms))
    for key, value in gossip_entries(cfg.gossip).items():
        c.insert_json5(key, json.dumps(value))
    if not secure(c, cfg.security, common_name, swarm):
        log.warning(
            "%s: Zenoh security is OFF (zenoh.security.mode: plain): anyone who reaches "
            "this session can read the swarm and command it", common_name,
        )  # fmt: skip
    return c


class SwarmBus:
    """One vehicle's Zenoh session and its declarations (implements
    :class:`companion.bus.interface.Bus`)."""

    def __init__(
        self,
        cfg: ZenohConfig,
        swarm: str,
        vehicle: int,
        sensed: bool = False,
        max_gap: float = max_drain_gap(1.0, 0.05),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.keys = SwarmKeys(swarm)
        self.vehicle = vehicle
        self._cfg, self._swarm, self._sensed_on = cfg, swarm, sensed
        self._lock = threading.Lock()  # what the callbacks fill
        self._swap = threading.Lock()  # the declared handles: a publish or a re-open swap
        self.counters: Counter[str] = Counter()  # re-opens and their failures (under _lock)
        self._alive: set[int] = set()
        self._left: set[int] = set()
        self._unconfirmed: set[int] = set()  # alive before a re-open, not yet heard since
        self._confirm_by = math.inf  # then they are taken to have left
        self._commands: list[bytes] = []
        self._commands_dropped = 0
        self._presence_dropped = 0
        self._pending: dict[int, StateMsg] = {}  # decoded since the last take, per sender
        # Pending states drained after a gap longer than ``max_gap`` (companion.bus.
        # drain_clock): sender → the time they are taken to have arrived.
        self._unknown_age: dict[int, float] = {}
        self._clock, self._max_gap = clock, max_gap
        self._drained_at = clock()
        self._rejects: Counter[str] = Counter()  # counted since the last take
        self._budget = MAX_DECODES_PER_TAKE
        self._arrived: deque[tuple[str, bytes]] = deque(maxlen=URGENT_RING)  # not yet drained
        self._wake_r, self._wake_w = os.pipe()  # one byte while _arrived has samples
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._woken = False  # a state that may be urgent waits (the pipe has its byte)
        self._key_ids: dict[str, int | None] = {}  # state key → its vehicle id (None: not one)
        self._own_state = self.keys.state(vehicle)  # our publications come back: dropped
        self._own_urgent = self.keys.urgent(vehicle)
        self._overtaken = Overtaken()  # urgent copies taken before their ring copy
        self._gaps = SequenceGaps()  # neighbours' states heard and lost on the way
        self._heard = self._missed = 0  # since the last take
        self._twin: bytes | None = None  # the newest state on our key from another session
        # Sensed obstacles (mission.sensing only): the newest message per sender.
        self._sensed = SensedInbox(self.keys, vehicle)
        self._closing = threading.Event()
        self._reopener: threading.Thread | None = None
        self.last_reopen_s = math.nan  # how long the last re-open took, to the new session
        self._d: _Declared | None = self._declare()  # None while re-opening

    def _declare(self) -> _Declared:
        """Open a session and declare everything on it (closed again if that fails)."""
        keys, vehicle = self.keys, self.vehicle
        s = zenoh.open(zenoh_config(self._cfg, vehicle_cn(vehicle), self._swarm))
        try:
            pub = s.declare_publisher(
                keys.state(vehicle), congestion_control=zenoh.CongestionControl.DROP,
                express=True, priority=zenoh.Priority.INTERACTIVE_HIGH,
            )  # fmt: skip
            d = _Declared(s, pub, s.declare_publisher(keys.status(vehicle)))
            d.urgent_pub = s.declare_publisher(
                keys.urgent(vehicle), congestion_control=zenoh.CongestionControl.DROP,
                express=True, priority=zenoh.Priority.INTERACTIVE_HIGH,
            )  # fmt: skip
            # States arrive at 20 Hz from every vehicle: into Zenoh's ring (Rust: no Python
            # per sample, the oldest dropped first), drained by poll_states.
            d.states = s.declare_subscriber(
                keys.every("state"), zenoh.handlers.RingChannel(STATE_RING)
            )
            d.subs += [
                d.states,
                s.declare_subscriber(keys.cmd(), self._on_command),
                s.declare_subscriber(keys.cmd(vehicle), self._on_command),
                s.liveliness().declare_subscriber(
                    keys.every("alive"), self._on_alive, history=True
                ),
                # A state that may be urgent comes on its sender's urgent key as well (after
                # the same state on its state key, on the same link and priority): the
                # callback keeps a copy and wakes the daemon once per drain. It runs on
                # Zenoh's own network thread (indirect=False): no Python thread.
                s.declare_subscriber(
                    keys.every("urgent"), zenoh.handlers.Callback(self._on_urgent, indirect=False)
                ),
            ]
            # Our own key, from other sessions only: a second daemon under our vehicle id
            # (companion.twins). The ring above drops our key: there it is our echo.
            d.subs.append(s.declare_subscriber(
                keys.state(vehicle), zenoh.handlers.Callback(self._on_twin, indirect=False),
                allowed_origin=zenoh.Locality.REMOTE,
            ))  # fmt: skip
            if self._sensed_on:
                d.sensed_pub = s.declare_publisher(keys.sensed(vehicle))
                d.subs.append(s.declare_subscriber(keys.every("sensed"), self._on_sensed))
            d.token = s.liveliness().declare_token(keys.alive(vehicle))
        except BaseException:
            s.close()
            raise
        return d

    @property
    def session(self) -> zenoh.Session:
        """The open session (RuntimeError while it is being re-opened)."""
        d = self._d
        if d is None:
            raise RuntimeError(f"vehicle {self.vehicle}: no Zenoh session (re-opening)")
        return d.session

    # Callbacks run on Zenoh's threads: copy and return. What they keep between two takes is
    # bounded here, not only in take(): a flood between ticks must not grow it.
    def _on_command(self, sample: Any) -> None:
        zbytes = sample.payload  # one longer than any command: counted, never copied (a copy
        # of 64 MiB, under the lock the tick's take waits on, took 54 ms)
        data = zbytes.to_bytes() if len(zbytes) <= MAX_COMMAND_BYTES else _OVERSIZE_COMMAND
        with self._lock:
            if len(self._commands) >= MAX_COMMANDS_PER_TAKE:
                self._commands_dropped += 1
                return
            self._commands.append(data)

    def _on_urgent(self, sample: Any) -> None:
        key = str(sample.key_expr)
        if key == self._own_urgent:  # ours, delivered back by our session: never a wake-up
            return
        data = _state_bytes(sample)
        with self._lock:
            self._arrived.append((key, data))
            if not self._woken:
                self._woken = True
                with contextlib.suppress(OSError):  # closed: the daemon is leaving
                    os.write(self._wake_w, b"\x01")

    def _on_twin(self, sample: Any) -> None:
        data = _state_bytes(sample)  # only the newest is kept: bounded
        with self._lock:
            self._twin = data

    def _on_sensed(self, sample: Any) -> None:
        zbytes = sample.payload
        size = len(zbytes)
        data = zbytes.to_bytes() if size <= MAX_SENSED_BYTES else None  # longer: not copied
        self._sensed.arrive(str(sample.key_expr), size, data)

    def _on_alive(self, sample: Any) -> None:
        change = self.keys.presence(sample)
        if change is None:
            return
        vid, present = change
        with self._lock:
            self._unconfirmed.discard(vid)
            if present:
                if len(self._alive) < MAX_PRESENCE or vid in self._alive:
                    self._alive.add(vid)
                else:
                    self._presence_dropped += 1
            else:
                self._alive.discard(vid)
                if len(self._left) < MAX_PRESENCE or vid in self._left:
                    self._left.add(vid)
                else:  # it stays in the neighbour table until it goes stale
                    self._presence_dropped += 1

    def publish_state(self, msg: StateMsg, urgent: bool = False) -> None:
        """Publish our state; ``urgent``: on our urgent key too, after it (it may call for a
        neighbour's early tick: it wakes them). Raises ValueError if the wire format cannot
        carry it."""
        if msg.vehicle != self.vehicle:
            raise ValueError(f"state of vehicle {msg.vehicle} on vehicle {self.vehicle}'s key")
        payload = codec.encode(msg)
        self._put(lambda d: d.pub, payload)
        if urgent:
            self._put(lambda d: d.urgent_pub, payload)

    def publish_status(self, status: Status) -> None:
        self._put(lambda d: d.status, status.to_json())

    def publish_sensed(self, items: list[Sensed]) -> None:
        """Share what we know of the sensed obstacles (nothing without sensing)."""
        if self._sensed_on:
            self._put(lambda d: d.sensed_pub, encode_sensed(self.vehicle, items))

    def _put(self, publisher: Callable[[_Declared], Any], payload: bytes) -> None:
        """Put on one of our publishers; while re-opening, the payload is dropped."""
        with self._swap:
            d = self._d
            if d is not None:
                publisher(d).put(payload)
                return
        with self._lock:
            self.counters["dropped_reopening"] += 1

    def wake_fd(self) -> int:
        """Readable while a state that may be urgent (heard on its sender's urgent key) waits
        for :meth:`poll_states` (one byte however many)."""
        return self._wake_r

    def arrived(self) -> bool:
        """A state that may be urgent waits for :meth:`poll_states` (a flag read: no system
        call, no lock)."""
        return self._woken

    def _drain_ring(self) -> list[tuple[str, bytes]]:
        """The states in Zenoh's ring (bounded: at most ``2 * STATE_RING``; not our own)."""
        d = self._d
        if d is None or d.states is None:
            return []
        out: list[tuple[str, bytes]] = []
        own = self._own_state
        try:
            for _ in range(2 * STATE_RING):
                sample = d.states.try_recv()
                if sample is None:
                    break
                key = str(sample.key_expr)
                if key == own:  # ours, delivered back by our session
                    continue
                out.append((key, _state_bytes(sample)))
        except Exception as err:  # undeclared under us by a re-open: the new one has it
            log.debug("vehicle %d: state ring: %s", self.vehicle, err)
        return out

    @property
    def urgent_duplicates(self) -> int:
        """Ring copies of a state dropped because its urgent copy was taken first."""
        return self._overtaken.duplicates  # (the urgent copy after its ring copy too)

    def poll_states(self) -> list[StateMsg]:
        """Drain and decode what arrived since the last drain: the newest valid state per
        sender of this batch (not our own). They are kept for the next :meth:`take` too, so
        each payload is decoded once. Cheap when nothing arrived. After a gap longer than
        ``max_gap`` since the last drain, the states drained are of unknown age: :meth:`take`
        gives the last drain's time for them (``Inbox.unknown_age``), and for those decoded
        at a drain before the gap and not yet taken (older still)."""
        now = self._clock()
        timed = arrival_bound(now, self._drained_at, self._max_gap)
        self._drained_at = now
        if timed is not None:
            for sender in self._pending:
                self._unknown_age.setdefault(sender, timed)
        urgent: deque[tuple[str, bytes]] = deque()
        if self._arrived or self._woken:
            with self._lock:
                urgent, self._arrived = self._arrived, deque(maxlen=URGENT_RING)
                if self._woken:
                    self._woken = False
                    with contextlib.suppress(BlockingIOError):
                        os.read(self._wake_r, 64)
        arrived: dict[str, list[bytes]] = {}
        twins = self._overtaken  # copies whose twin on the other key was taken a drain earlier
        for key, data in self._drain_ring():
            if twins and twins.twin(key, data, urgent=False):
                continue  # its urgent copy was taken first: a duplicate, not a replay
            arrived.setdefault(key, []).append(data)
        both: set[str] = set()  # keys whose two copies came in this drain
        for key, data in urgent:  # the same state on its state key came first, normally
            vid = self.keys.vehicle_in(key, "urgent")
            state_key = key if vid is None else self.keys.state(vid)
            samples = arrived.setdefault(state_key, [])
            if data in samples:
                both.add(state_key)
            elif not (twins and twins.twin(state_key, data, urgent=True)):
                samples.append(data)  # it overtook its ring copy: it is the newest
                twins.took(state_key, data, urgent=True)
        fresh: list[StateMsg] = []
        pending, rejects, ids, gaps = self._pending, self._rejects, self._key_ids, self._gaps
        unknown = self._unknown_age
        for key, samples in arrived.items():
            vid = ids.get(key, -1)
            if vid == -1:
                vid = self.keys.vehicle_in(key, "state")
                if len(ids) < MAX_KEY_IDS:  # bounded: a flood of keys is parsed each time
                    ids[key] = vid
            if vid is None:
                rejects["reject_key"] += 1
                continue
            if vid == self.vehicle:
                continue
            if vid not in pending and len(pending) >= MAX_STATES_PER_TAKE:
                rejects["reject_excess_states"] += 1
                continue
            heard, missed = gaps.count(vid, map(sender_sequence, samples))
            self._heard += heard
            self._missed += missed
            # The newest *valid* one, so garbage on a sender's key cannot hide its state;
            # once the budget is spent, only the newest of each key.
            for data in reversed(samples[-max(self._budget, 1) :]):
                self._budget -= 1
                try:
                    msg = codec.decode(data, vid)
                except PayloadError as err:
                    rejects[f"reject_{err.reason}"] += 1
                    continue
                pending[vid] = msg
                if timed is not None:
                    unknown[vid] = timed
                elif unknown:
                    unknown.pop(vid, None)  # a newer one, drained on time
                fresh.append(msg)
                if key not in both:  # an urgent copy of it may follow (a few dict operations)
                    twins.took(key, data, urgent=False)
                break
        return fresh

    def take(self) -> Inbox:
        """What arrived since the last call, decoded: the newest valid state per sender
        (not our own), commands in arrival order, who is alive, who left; the rest counted.
        Bounded work: at most ``STATE_RING`` samples kept between two drains,
        ``MAX_DECODES_PER_TAKE`` decodes between two takes (then one per key),
        ``MAX_STATES_PER_TAKE`` senders."""
        self.poll_states()
        states = list(self._pending.values())
        rejects, unknown_age = self._rejects, self._unknown_age
        self._pending, self._rejects, self._budget = {}, Counter(), MAX_DECODES_PER_TAKE
        self._unknown_age = {}
        with self._lock:
            raw, self._commands = self._commands, []
            dropped, self._commands_dropped = self._commands_dropped, 0
            unkept, self._presence_dropped = self._presence_dropped, 0
            if self._unconfirmed and time.monotonic() > self._confirm_by:
                self._alive -= self._unconfirmed  # not present in the new session
                self._left |= self._unconfirmed
                self._unconfirmed = set()
            left, self._left = frozenset(self._left), set()
            alive = frozenset(self._alive)
            twin_data, self._twin = self._twin, None
        commands: list[OperatorCommand] = []
        for payload in raw:
            try:
                commands.append(decode_command(payload))
            except FormatError:
                rejects["reject_command"] += 1
        if dropped:
            rejects["reject_excess_commands"] += dropped
        if unkept:
            rejects["reject_excess_presence"] += unkept
        sensed, sensed_rejects = self._sensed.drain()
        rejects.update(sensed_rejects)
        twin = None
        if twin_data is not None:
            try:
                twin = codec.decode(twin_data, self.vehicle)
            except PayloadError as err:
                rejects[f"reject_twin_{err.reason}"] += 1
        heard, missed, self._heard, self._missed = self._heard, self._missed, 0, 0
        return Inbox(
            states, commands, alive, left, rejects, sensed, unknown_age, twin, heard, missed
        )

    def reopen(self) -> bool:
        """Start re-opening the session on a thread of its own (the daemon never waits):
        undeclare everything, close the session, open a new one with the same config and
        declare everything again. Meanwhile publishes are dropped and what arrived but was
        not taken is dropped; presence is kept until the new session's liveliness history
        has had ``2 × lease`` to confirm it. An open that fails is logged, counted and tried
        again (1 s, doubling to 30 s) until it succeeds or the bus closes. False: one is
        under way, or the bus is closing. Never raises."""
        with self._swap:
            if self._closing.is_set() or (self._reopener and self._reopener.is_alive()):
                return False
            worker = threading.Thread(
                target=self._reopen, name=f"zenoh reopen {self.vehicle}", daemon=True
            )
            try:
                worker.start()
            except RuntimeError:  # no thread to be had: the next back-off tries again
                log.warning("vehicle %d: no thread to re-open the Zenoh session", self.vehicle)
                return False
            self._reopener = worker
        return True

    def _reopen(self) -> None:
        started = time.monotonic()
        with self._swap:
            old, self._d = self._d, None
        with self._lock:
            self._unconfirmed, self._confirm_by = set(self._alive), math.inf
            self._arrived.clear()
            self._commands.clear()
        if old is not None:
            try:
                old.close()
            except Exception as err:  # its handles are gone: a new session is opened anyway
                log.warning("vehicle %d: closing the old Zenoh session: %s", self.vehicle, err)
        retry = REOPEN_RETRY
        while not self._closing.is_set():
            try:
                new: _Declared | None = self._declare()
            except Exception as err:
                with self._lock:
                    self.counters["reopen_failed"] += 1
                log.warning("vehicle %d: re-opening the Zenoh session failed (%s): again in "
                            "%.0f s", self.vehicle, err, retry)  # fmt: skip
                self._closing.wait(retry)
                retry = min(2.0 * retry, MAX_REOPEN_RETRY)
                continue
            with self._swap:
                if not self._closing.is_set():
                    self._d, new = new, None
            if new is not None:  # closed meanwhile
                with contextlib.suppress(Exception):
                    new.close()
                return
            took = time.monotonic() - started
            with self._lock:
                self._confirm_by = time.monotonic() + 2.0 * self._cfg.lease_ms / 1000.0
                self.counters["reopened"] += 1
            self.last_reopen_s = took
            log.info("vehicle %d: Zenoh session re-opened in %.3f s", self.vehicle, took)
            return

    def close(self) -> None:
        self._closing.set()
        worker = self._reopener
        if worker is not None:
            worker.join(CLOSE_WAIT)  # an open under way; if it hangs, it closes its own
        with self._swap:
            d, self._d = self._d, None
        try:
            if d is not None:
                d.close()
        finally:
            with self._lock:
                self._woken = True  # a late callback writes nothing to a closed (reused) fd
            os.close(self._wake_r)
            os.close(self._wake_w)


def _state_bytes(sample: Any) -> bytes:
    """A state sample's payload; one longer than any state is counted, never copied."""
    zbytes = sample.payload
    return zbytes.to_bytes() if len(zbytes) <= codec.MAX_PAYLOAD else _OVERSIZE


@dataclass
class _Declared:
    """One session and what is declared on it: undeclared before it closes (no hang)."""

    session: zenoh.Session
    pub: Any
    status: Any
    sensed_pub: Any = None
    urgent_pub: Any = None
    states: Any = None  # the state subscriber's ring (also in ``subs``)
    subs: list[Any] = field(default_factory=list)
    token: Any = None

    def close(self) -> None:
        try:
            for sub in self.subs:
                sub.undeclare()
            for handle in (self.token, self.sensed_pub, self.urgent_pub, self.pub, self.status):
                if handle is not None:
                    handle.undeclare()
        finally:
            self.session.close()
