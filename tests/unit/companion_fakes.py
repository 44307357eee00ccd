"""Fakes for driving :class:`companion.daemon.Companion` one tick at a time: an autopilot,
a bus and a clock that a test sets by hand (no sockets, no threads)."""

from __future__ import annotations

import math
import os
import select
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

from companion.autopilot.interface import (
    CommandResult,
    EntryStep,
    FlightMode,
    LandedState,
    Request,
    Telemetry,
)
from companion.autopilot.profiles import profile_for
from companion.bus.codec import StateMsg
from companion.bus.interface import Inbox
from companion.bus.vocabulary import Status
from companion.config import CompanionConfig
from companion.daemon import Companion
from companion.mission.sensing import Sensed
from swarm_common.geodesy import GeoPoint, ned_to_geodetic

PX4 = 12  # MAV_AUTOPILOT_PX4


class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@dataclass
class FakeAutopilot:
    """An autopilot that does what it is asked at once (unless told to refuse)."""

    clock: FakeClock
    origin: GeoPoint
    telemetry: Telemetry = field(default_factory=Telemetry)
    counters: Counter[str] = field(default_factory=Counter)
    autopilot_type: int = PX4
    link_up: bool = True
    refuse: set[Request] = field(default_factory=set)
    requests: list[Request] = field(default_factory=list)
    setpoints: list[tuple[float, float, float]] = field(default_factory=list)
    opened: int = 0
    _results: dict[Request, CommandResult] = field(default_factory=dict)

    @property
    def profile(self) -> Any:
        return profile_for(self.autopilot_type)

    @property
    def connected(self) -> bool:
        return self.link_up

    def open(self) -> None:
        self.opened += 1

    def close(self) -> None:
        pass

    def fileno(self) -> int | None:
        return None

    def poll(self) -> None:
        if self.link_up:
            self.telemetry.heartbeat_at = self.clock()

    def receive(self) -> None:
        self.poll()

    def request(self, what: Request, value: float = math.nan) -> None:
        self.requests.append(what)
        if what in self.refuse:
            self._results[what] = CommandResult.DENIED
            return
        self._results[what] = CommandResult.ACCEPTED
        t = self.telemetry
        if what is Request.OFFBOARD:
            t.mode = FlightMode.OFFBOARD
        elif what is Request.ARM:
            t.armed = True
        elif what is Request.HOLD:
            t.mode = FlightMode.HOLD

    def pending(self, what: Request) -> bool:
        return False

    def result(self, what: Request) -> CommandResult | None:
        return self._results.get(what)

    def send_velocity(self, vn: float, ve: float, vd: float) -> None:
        self.setpoints.append((vn, ve, vd))

    # Test controls.
    def place(self, north: float, east: float, down: float, vel=(0.0, 0.0, 0.0)) -> None:
        """Report a position in the swarm frame, received now."""
        g = ned_to_geodetic(north, east, down, self.origin)
        t = self.telemetry
        t.lat, t.lon, t.alt, t.vel, t.received = g.lat_deg, g.lon_deg, g.alt_m, vel, self.clock()

    def entry(self) -> EntryStep:
        return self.profile.entry_step(self.telemetry)


@dataclass
class FakeBus:
    inboxes: list[Inbox] = field(default_factory=list)
    alive: frozenset[int] = frozenset()
    states: list[StateMsg] = field(default_factory=list)
    statuses: list[Status] = field(default_factory=list)
    sensed: list[list[Sensed]] = field(default_factory=list)
    closed: bool = False
    reopens: int = 0  # reopen() calls
    arriving: list[StateMsg] = field(default_factory=list)  # seen by the next poll_states
    _wake: tuple[int, int] | None = None  # a real pipe, as the Zenoh bus's
    urgent: list[StateMsg] = field(default_factory=list)  # published as urgent too

    def arrive(self, *msgs: StateMsg) -> None:
        """States arriving between ticks: the wake-up descriptor becomes readable."""
        self.arriving += msgs
        self.wake_fd()
        assert self._wake is not None
        os.write(self._wake[1], b"\x01")

    def wake_fd(self) -> int:
        if self._wake is None:
            self._wake = os.pipe()
        return self._wake[0]

    def arrived(self) -> bool:
        return bool(self.arriving)

    def poll_states(self) -> list[StateMsg]:
        """What arrived, for a look between ticks; it is in the next take too."""
        fresh, self.arriving = self.arriving, []
        if self._wake is not None and select.select([self._wake[0]], [], [], 0)[0]:
            os.read(self._wake[0], 64)
        if fresh:
            inbox = self.inboxes.pop(0) if self.inboxes else Inbox(alive=self.alive)
            self.inboxes.insert(0, replace(inbox, states=[*inbox.states, *fresh]))
        return fresh

    def take(self) -> Inbox:
        if self.inboxes:
            return self.inboxes.pop(0)
        return Inbox(alive=self.alive)

    def publish_state(self, msg: StateMsg, urgent: bool = False) -> None:
        self.states.append(msg)
        if urgent:
            self.urgent.append(msg)

    def publish_status(self, status: Status) -> None:
        self.statuses.append(status)

    def publish_sensed(self, items: list[Sensed]) -> None:
        self.sensed.append(list(items))

    def reopen(self) -> bool:
        self.reopens += 1
        return True

    def close(self) -> None:
        self.closed = True
        if self._wake is not None:
            os.close(self._wake[0])
            os.close(self._wake[1])
            self._wake = None


def companion(cfg: CompanionConfig | None = None, vehicle: int = 0) -> Companion:
    """A companion on fakes, its autopilot ready on the ground at the swarm origin."""
    cfg = cfg or CompanionConfig()
    clock = FakeClock()
    origin = GeoPoint(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt)
    ap = FakeAutopilot(clock, origin)
    ap.telemetry.ready = True
    ap.telemetry.landed = LandedState.ON_GROUND
    ap.place(0.0, 0.0, 0.0)
    return Companion(cfg, vehicle, ap, FakeBus(alive=frozenset({vehicle})), clock)
