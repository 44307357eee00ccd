"""Observing one tick: our own state in the swarm frame, and what the bus brought.

Pure functions of the autopilot's telemetry and the decoded inbox: no I/O, no clock.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from companion.autopilot.interface import LandedState, Telemetry
from companion.bus.interface import Inbox, OperatorCommand
from companion.neighbours import NeighbourTable
from companion.safety import OwnState
from swarm_common.geodesy import GeoPoint, NedFrame

AIRBORNE_ABOVE_M = 1.0  # higher than this above the swarm origin counts as in the air
_AIRBORNE_STATES = (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)


def own_state(t: Telemetry, origin: GeoPoint | NedFrame, now: float) -> OwnState | None:
    """Our position and velocity in the swarm frame (NED about ``origin``; a daemon passes
    its :class:`~swarm_common.geodesy.NedFrame`, made once), or None if the autopilot has
    not reported a finite position yet."""
    if not math.isfinite(t.lat + t.lon + t.alt):
        return None
    frame = origin if isinstance(origin, NedFrame) else NedFrame(origin)
    n, e, d = frame.ned(t.lat, t.lon, t.alt)
    return OwnState(np.array([n, e, d]), np.array(t.vel, dtype=float), now - t.received, t.lag)


def in_air(t: Telemetry, own: OwnState | None) -> bool:
    """The autopilot says so, or we are clearly above the ground."""
    altitude = -float(own.pos[2]) if own is not None else 0.0
    return t.landed in _AIRBORNE_STATES or altitude > AIRBORNE_ABOVE_M


@dataclass(frozen=True)
class Arrivals:
    """What the bus brought this tick, once the neighbour table has taken it in."""

    command: OperatorCommand | None  # the newest operator command, if any
    alive: frozenset[int]  # presence is the authority on who is in the swarm
    rejects: Counter[str]


CLOCK_SKEW = 5.0  # s of wall-clock difference tolerated between an operator and us
MAX_TTL = 60.0  # s: a command valid for longer than this was made to be replayed
LIFETIME = MAX_TTL + 2.0 * CLOCK_SKEW  # s: the longest a command we obey can be valid
CAPACITY = 4096  # ids a gate holds


class CommandGate:
    """Operator commands are obeyed once, before they expire: an expired command, one
    valid for too long, and an id already obeyed are refused (a recording replayed on the
    bus moves nothing). Expiry is on wall clocks: the operator's and ours may differ by up
    to ``CLOCK_SKEW`` (GPS or NTP time on both).

    "Once" must not rest on the wall clock, which steps (a wrong GPS or NTP time, then its
    correction): the ids obeyed are kept, oldest first, up to ``capacity``, and none goes
    before :data:`LIFETIME` has passed on the monotonic clock since it was obeyed. Forgetting
    by wall-clock expiry (as before session 13) let a step forward forget an id and a step
    back make its replay valid again. Ids are the operator's own (unique per command), so
    keeping them never refuses a new command; only ``capacity`` commands within one
    ``LIFETIME`` are refused (``too_many``). While our wall clock is wrong, new commands are
    judged by it (a clock stepped forward refuses them as ``expired``); they are obeyed again
    from its correction on, nothing is remembered against them.

    Across a restart: ``known`` are ids a former process obeyed (``companion.obeyed_log``),
    refused as replays for this process's life and never counted against ``capacity`` (a
    full file must not make a fresh ``land`` wait as ``too_many``), and ``remember`` is told
    each id obeyed, before it is obeyed (with the ids held, oldest first, should it want
    them), so a command recorded before a restart is not obeyed again after it. A genuine
    command the former process had not obeyed yet is obeyed when the operator's tool
    repeats it."""

    def __init__(
        self,
        wall: Callable[[], float] = time.time,
        capacity: int = CAPACITY,
        clock: Callable[[], float] = time.monotonic,
        known: Iterable[str] = (),
        remember: Callable[[str, Callable[[], list[str]]], None] | None = None,
        close: Callable[[], None] | None = None,
    ) -> None:
        self.wall, self.clock = wall, clock
        self.capacity = capacity
        self._seen: dict[str, float] = {}  # id → when obeyed (monotonic), oldest first
        self._known = frozenset(known)  # obeyed by a former process
        self.remember = remember
        self._close = close  # what ``remember`` writes to, closed with the daemon

    def close(self) -> None:
        if self._close is not None:
            self._close()

    def refusal(self, cmd: OperatorCommand) -> str | None:
        """Why ``cmd`` must not be obeyed (None: obey it, and never again)."""
        now = self.wall()
        if cmd.expires + CLOCK_SKEW < now:
            return "expired"
        if cmd.expires - now > MAX_TTL + CLOCK_SKEW:
            return "expiry_too_far"
        seen = self._seen
        if cmd.id in seen or cmd.id in self._known:
            return "replayed"
        if len(seen) >= self.capacity:
            oldest = next(iter(seen))
            if self.clock() - seen[oldest] < LIFETIME:
                return "too_many"
            del seen[oldest]
        seen[cmd.id] = self.clock()
        if self.remember is not None:
            self.remember(cmd.id, lambda: list(seen))
        return None


def take_in(inbox: Inbox, table: NeighbourTable, gate: CommandGate) -> Arrivals:
    """Put the inbox's states into the table (replays refused), forget who left, and pass
    the commands the gate lets through (the newest is the one obeyed)."""
    rejects = Counter(inbox.rejects)
    for vehicle in inbox.left:
        table.remove(vehicle)
    for why in table.admit_all(inbox.states, inbox.unknown_age):
        rejects[f"reject_{why}"] += 1
    if inbox.twin is not None:
        rejects[f"reject_{table.admit_twin(inbox.twin)}"] += 1
    command = None
    for cmd in inbox.commands:
        refused = gate.refusal(cmd)
        if refused is None:
            command = cmd
        else:
            rejects[f"reject_command_{refused}"] += 1
    return Arrivals(command, inbox.alive, rejects)
