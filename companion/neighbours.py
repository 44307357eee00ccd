"""The neighbour table: the newest state per vehicle, its age, and who is in the ring.

Ages are on the receiver's monotonic clock (the sender's stamp is informational), so clock
differences between machines never make data look fresh. With :class:`Limits`, every
state is first checked against physics and the mission (:mod:`companion.plausibility`):
a replay, a replaced boot (:mod:`companion.boots`) or an impossible move is refused;
impossible progress is stripped (the vehicle stays visible, its progress is not adopted).
Without limits only replays and replaced boots are refused.

A vehicle that falls silent (its state goes stale, or its presence token goes away) is not
forgotten: it becomes a :class:`~companion.ghosts.Ghost`, an obstacle the separation guard
keeps clear of. A vehicle that says it is out of the ring (holding, landing, landed) stays
a ring member for ``ring_grace`` seconds, so that a brief hold does not re-space the ring,
and is an obstacle after that.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from typing import Any, NamedTuple

from companion.boots import BootOrder
from companion.bus.codec import FORMED, IN_RING, StateMsg
from companion.ghosts import Ghosts
from companion.mission.progress import Phase
from companion.plausibility import Held, Limits, check, serial_newer
from companion.twins import Twins

MAX_REMEMBERED = 1024  # ids remembered past their state (boots, out-of-ring times): bounded


def trim(table: dict[int, Any], keep: dict[int, Any]) -> None:
    """Forget the oldest-entered ids of ``table`` not in ``keep`` until at most
    :data:`MAX_REMEMBERED` remain (a flood of made-up ids in plain mode cannot grow it)."""
    excess = len(table) - MAX_REMEMBERED
    if excess > 0:
        for vid in [v for v in table if v not in keep][:excess]:
            del table[vid]


class Entry(NamedTuple):
    msg: StateMsg
    received: float  # receiver's monotonic time


class NeighbourTable:
    """Latest state of every other vehicle heard from."""

    def __init__(
        self,
        own_id: int,
        stale_after: float,
        clock: Callable[[], float] = time.monotonic,
        limits: Limits | None = None,
    ) -> None:
        self.own_id = own_id
        self.stale_after = stale_after
        self.clock = clock
        self.limits = limits
        self._latest: dict[int, Entry] = {}
        self._raw: dict[int, Held] = {}  # the last accepted state as it was sent
        self.boots = BootOrder()  # outlives staleness: a replaced boot stays refused
        self._out_since: dict[int, float] = {}  # when each out-of-ring vehicle said so first
        self.ghosts = Ghosts()
        self.twins = Twins()  # second daemons under one id: obstacles (companion.twins)
        self.counters: Counter[str] = Counter()

    def admit(self, msg: StateMsg) -> str | None:
        """Take ``msg`` in; returns why it was refused (None: kept)."""
        return self._admit(msg, self.clock())

    def admit_all(
        self, msgs: Iterable[StateMsg], unknown_age: Mapping[int, float] | None = None
    ) -> list[str]:
        """Take a tick's states in, in order, all received now except those of
        ``unknown_age`` (sender → the earlier time its state is taken to have arrived: after
        a stall of ours); the refusals' reasons."""
        now = self.clock()
        admit = self._admit
        if not unknown_age:
            return [why for msg in msgs if (why := admit(msg, now)) is not None]
        self.counters["unknown_age"] += len(unknown_age)
        return [
            why
            for msg in msgs
            if (why := admit(msg, now, unknown_age.get(msg.vehicle))) is not None
        ]

    def _admit(self, msg: StateMsg, now: float, arrived: float | None = None) -> str | None:
        """``now`` judges the state (physics, boots); ``arrived`` (default ``now``) is the
        time it is kept as received (its age)."""
        vid, boot = msg.vehicle, msg.boot
        counters = self.counters
        if vid == self.own_id:
            counters["own_echo"] += 1
            return "own_echo"
        boots = self.boots
        current = boots.current.get(vid)
        same_boot = current is not None and current[0] == boot  # the usual case: no refusal
        if not same_boot:
            old_boot = boots.refusal(vid, boot, now)
            live = current is not None and now - current[1] <= self.stale_after
            if old_boot is not None and not live and self.twins.declared(vid, boot):
                # A twin outlived the boot believed (the operator stopped that one): it is
                # the vehicle now, heard again (before: refused for good, flying unseen).
                boots.reinstate(vid, boot, now)
                counters["twin_reinstated"] += 1
                old_boot = None
            if old_boot is not None:
                # A refused boot still speaking while the current one is heard: a second
                # daemon under this id (companion.twins), not a late state of a restart.
                if live and self.twins.heard(msg, now):
                    old_boot = "twin"
                counters[old_boot] += 1
                return old_boot
            self.twins.forget(vid, boot)  # believed now: not an obstacle beside itself
        latest = self._latest
        raw = self._raw.get(vid) if vid in latest else None
        kept = msg
        limits = self.limits
        if limits is not None:
            refused, distrusted = check(msg, raw, now, limits)
            if refused is not None:
                counters[refused] += 1
                return refused
            if distrusted is not None:
                counters[f"distrusted_{distrusted}"] += 1
                kept = msg._replace(phase=int(Phase.FORM), s=0.0, speed=0.0,
                                    flags=msg.flags & ~FORMED)  # fmt: skip
        else:
            refused = _replay(msg, raw)
            if refused is not None:
                counters[refused] += 1
                return refused
        if same_boot:  # BootOrder.heard's step for the current boot: it is heard again
            boots.current[vid] = (boot, now)
        elif boots.heard(vid, boot, now):
            counters["restarted"] += 1
        received = now if arrived is None else min(_arrival(msg, raw, arrived), now)
        self._raw[vid] = Held(msg, received)
        latest[vid] = Entry(kept, received)
        if msg.flags & IN_RING:
            if self._out_since:
                self._out_since.pop(vid, None)
        else:
            self._out_since.setdefault(vid, received)
            trim(self._out_since, latest)
        if self.ghosts.discard(vid):
            counters["ghost_heard_again"] += 1
        counters["accepted"] += 1
        return None

    def admit_twin(self, msg: StateMsg) -> str:
        """A state on our own key from another session: a second daemon under our id, kept
        as an obstacle (companion.twins) once ``TWIN_AFTER`` plausible states of its boot
        came with rising sequence numbers (one stray state on our key is not a vehicle); the
        refusal's reason."""
        now = self.clock()
        if self.limits is not None and check(msg, None, now, self.limits)[0] is not None:
            self.counters["twin_own_implausible"] += 1
            return "twin_own_implausible"
        self.twins.heard(msg, now)
        self.counters["twin_own"] += 1
        return "twin_own"

    def remembered(self) -> int:
        """How many ids are remembered past their state (the larger of the two tables)."""
        return max(len(self.boots), len(self._out_since))

    def latest(self) -> list[Entry]:
        """Every kept entry, stale or not (nothing dropped: see :meth:`fresh`)."""
        return list(self._latest.values())

    def entry(self, vehicle: int) -> Entry | None:
        """The latest kept state of ``vehicle`` (stale or not), if any."""
        return self._latest.get(vehicle)

    def in_ring(self, vehicle: int, grace: float) -> bool:
        """``vehicle`` flies the formation, or left it less than ``grace`` seconds ago."""
        since = self._out_since.get(vehicle)
        return since is None or self.clock() - since < grace

    def out_of_ring(self, grace: float) -> set[int]:
        """The vehicles :meth:`in_ring` says are not (out of the formation for ``grace``
        seconds or more), at one clock reading for all."""
        if not self._out_since:
            return set()
        now = self.clock()
        return {v for v, since in self._out_since.items() if not now - since < grace}

    def remove(self, vehicle: int) -> None:
        """A vehicle's presence token went away: it becomes a ghost."""
        self._raw.pop(vehicle, None)
        entry = self._latest.pop(vehicle, None)
        if entry is not None:
            self.ghosts.add(entry.msg, entry.received)
            self.counters["left"] += 1

    def fresh(self) -> list[Entry]:
        """Entries younger than ``stale_after``; older ones are dropped."""
        now = self.clock()
        for vid in [v for v, e in self._latest.items() if now - e.received > self.stale_after]:
            entry = self._latest.pop(vid)
            self._raw.pop(vid, None)
            self.ghosts.add(entry.msg, entry.received)
            self.counters["stale_dropped"] += 1
        return list(self._latest.values())


def _arrival(msg: StateMsg, raw: Held | None, bound: float) -> float:
    """When a state of unknown age (drained after a stall of ours) is taken to have arrived:
    its sender's stamps (one clock within a boot) say how long after the state we held it
    was sent, which on our clock is that state's receipt plus the difference; never before
    ``bound`` (the drain before the stall). Without such a state, ``bound``. Too old would
    be wrong too: neighbours' positions and progress are extrapolated over their age, so a
    live neighbour's state timed a whole stall early put it that far ahead (a 0.7 s stall on
    a loaded host: the ring's progress ran 8 m ahead of its vehicles)."""
    if raw is None or raw.msg.boot != msg.boot:
        return bound
    return max(bound, raw.received + (msg.stamp - raw.msg.stamp))


def _replay(msg: StateMsg, raw: Held | None) -> str | None:
    if raw is not None and raw.msg.boot == msg.boot and not serial_newer(msg.seq, raw.msg.seq):
        return "replayed"
    return None
