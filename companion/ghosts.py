"""Vehicles that fell silent: kept as obstacles, never as ring slots.

A companion that dies leaves its vehicle where it was: its autopilot's own failsafe stops
it (PX4 holds or lands after COM_OF_LOSS_T, ArduPilot brakes after GUID_TIMEOUT), but for
a moment it may still move. So the last state is extrapolated along its velocity for
``coast`` seconds, then held, and the distance the others keep from it grows with the
time since it was last heard (drift, wind, a slow descent), up to a cap. A ghost ends
when its vehicle is heard again or the operator clears it; never by itself.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from companion.bus.codec import StateMsg


@dataclass(frozen=True)
class GhostModel:
    """How far a silent vehicle may have gone."""

    coast: float = 1.0  # s of its last velocity before its failsafe has stopped it
    drift: float = 0.3  # m/s of uncertainty growth after that
    max_margin: float = 15.0  # m: the uncertainty never grows beyond this


@dataclass(frozen=True)
class Ghost:
    msg: StateMsg
    since: float  # receiver's monotonic time of its last state

    def position(self, now: float, model: GhostModel) -> tuple[float, float, float]:
        """Where it most likely is (swarm frame, m)."""
        t = min(max(now - self.since, 0.0), model.coast)
        p, v = self.msg.pos, self.msg.vel
        return (p[0] + v[0] * t, p[1] + v[1] * t, p[2] + v[2] * t)

    def margin(self, now: float, model: GhostModel) -> float:
        """How far from :meth:`position` it may be (m)."""
        age = max(now - self.since, 0.0)
        speed = math.hypot(self.msg.vel[0], self.msg.vel[1])
        grown = 0.5 * speed * min(age, model.coast) + model.drift * age
        return min(grown, model.max_margin)


MAX_GHOSTS = 256  # bounded: a flood of made-up ids (plain mode) cannot grow the work


class Ghosts:
    """The silent vehicles one companion keeps clear of (at most ``MAX_GHOSTS``; past that
    the one silent longest is forgotten first)."""

    def __init__(self) -> None:
        self._by_id: dict[int, Ghost] = {}

    def add(self, msg: StateMsg, since: float) -> None:
        self._by_id[msg.vehicle] = Ghost(msg, since)
        if len(self._by_id) > MAX_GHOSTS:
            oldest = min(self._by_id.values(), key=lambda g: g.since)
            del self._by_id[oldest.msg.vehicle]

    def discard(self, vehicle: int) -> bool:
        """Forget a ghost (heard again, or cleared); True if there was one."""
        return self._by_id.pop(vehicle, None) is not None

    def clear(self) -> int:
        """Forget every ghost (the operator's word); how many there were."""
        n = len(self._by_id)
        self._by_id.clear()
        return n

    def __iter__(self) -> Iterator[Ghost]:
        return iter(list(self._by_id.values()))

    def __len__(self) -> int:
        return len(self._by_id)

    def ids(self) -> list[int]:
        return sorted(self._by_id)
