"""Two live daemons under one vehicle id (a copy-pasted config, or a copied certificate).

Both fly to the same ring slot, each blind to the other: a companion drops every state on
its own key as its own echo, and the others believe one boot of an id at a time (the later
one replaces the earlier for good, :mod:`companion.boots`). Measured (session 15: three
companions on the simulator, two of them vehicle 1): the two came to 0.00 m of each other
and nobody said anything. A *twin* is such a second daemon:

* under our own id: a state on our own key from another Zenoh session (the bus hears it
  apart from our echo, ``Inbox.twin``): ``TWIN_AFTER`` plausible ones of a boot with rising
  sequence numbers (one stray state on our key is no vehicle: a flood's held us);
* under a neighbour's id: states of a boot refused (``old_boot``) while the current boot of
  that id is fresh, ``TWIN_AFTER`` of them with rising sequence numbers (one late state of
  a boot just replaced by a restart is not a twin).

A twin is kept as an obstacle, with the ghosts' model (its last state coasted, then held,
its margin growing with its silence), never as a ring slot; it ends when the operator sends
``clear``, or when its boot is the one believed (the other daemon gone silent, it is
reinstated: :meth:`companion.boots.BootOrder.reinstate`). Pure: times are the receiver's
monotonic clock. Bounded: ``MAX_TWINS``.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

from companion.bus.codec import StateMsg
from companion.ghosts import Ghost
from companion.plausibility import serial_newer

TWIN_AFTER = 3  # states of a refused boot, rising, before it counts as a second daemon
MAX_TWINS = 16  # (vehicle, boot) pairs kept; past that the one silent longest goes


class _Seen(NamedTuple):
    ghost: Ghost  # its newest state and when it came
    heard: int  # states with rising sequence numbers heard so far


class Twins:
    """The second daemons heard, per (vehicle id, boot)."""

    def __init__(self) -> None:
        self._seen: dict[tuple[int, int], _Seen] = {}
        self.new: list[StateMsg] = []  # declared since the daemon last looked (it logs them)

    def heard(self, msg: StateMsg, now: float) -> bool:
        """A state of a second daemon, maybe; True if ``msg``'s (vehicle, boot) is a twin
        (``TWIN_AFTER`` of its states heard, with rising sequence numbers)."""
        key = (msg.vehicle, msg.boot)
        seen = self._seen.get(key)
        before = 0 if seen is None else seen.heard
        if seen is not None and not serial_newer(msg.seq, seen.ghost.msg.seq):
            return before >= TWIN_AFTER  # a repeat or an older one: nothing new
        count = before + 1
        self._seen[key] = _Seen(Ghost(msg, now), count)
        if before < TWIN_AFTER <= count:
            self.new.append(msg)
        if len(self._seen) > MAX_TWINS:
            oldest = min(self._seen, key=lambda k: self._seen[k].ghost.since)
            del self._seen[oldest]
        return count >= TWIN_AFTER

    def __iter__(self) -> Iterator[Ghost]:
        """Every declared twin, as a ghost (an obstacle)."""
        return (s.ghost for s in self._seen.values() if s.heard >= TWIN_AFTER)

    def declared(self, vehicle: int, boot: int) -> bool:
        """Whether ``vehicle``'s ``boot`` is a declared twin."""
        seen = self._seen.get((vehicle, boot))
        return seen is not None and seen.heard >= TWIN_AFTER

    def forget(self, vehicle: int, boot: int) -> None:
        """``vehicle``'s ``boot`` is the one believed now: no longer an obstacle beside it."""
        self._seen.pop((vehicle, boot), None)

    def last_heard(self, vehicle: int) -> float | None:
        """When a declared twin of ``vehicle`` was last heard (None: never)."""
        times = [g.since for g in self if g.msg.vehicle == vehicle]
        return max(times) if times else None

    def clear(self) -> int:
        """The operator's ``clear``: forget every twin; how many there were."""
        n = sum(1 for _ in self)
        self._seen.clear()
        return n
