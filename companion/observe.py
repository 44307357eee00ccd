"""Observing one tick: our own state in the swarm frame, and what the bus brought.

Pure functions of the autopilot's telemetry and the decoded inbox: no I/O, no clock.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from companion.autopilot.interface import LandedState, Telemetry
from companion.bus.interface import Inbox, OperatorCommand
from companion.neighbours import NeighbourTable
from companion.safety import OwnState
from swarm_common.geodesy import GeoPoint, geodetic_to_ned

AIRBORNE_ABOVE_M = 1.0  # higher than this above the swarm origin counts as in the air
_AIRBORNE_STATES = (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)


def own_state(t: Telemetry, origin: GeoPoint, now: float) -> OwnState | None:
    """Our position and velocity in the swarm frame (NED about ``origin``), or None if
    the autopilot has not reported a finite position yet."""
    if not math.isfinite(t.lat + t.lon + t.alt):
        return None
    n, e, d = geodetic_to_ned(t.lat, t.lon, t.alt, origin)
    return OwnState(np.array([n, e, d]), np.array(t.vel, dtype=float), now - t.received)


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


def take_in(inbox: Inbox, table: NeighbourTable) -> Arrivals:
    """Put the inbox's states into the table (replays refused) and forget who left."""
    rejects = Counter(inbox.rejects)
    for vehicle in inbox.left:
        table.remove(vehicle)
    for msg in inbox.states:
        refused = table.admit(msg)
        if refused is not None:
            rejects[f"reject_{refused}"] += 1
    command = inbox.commands[-1] if inbox.commands else None
    return Arrivals(command, inbox.alive, rejects)
