"""One simulated autopilot: its flight behaviour and its MAVLink side, composed.

No sockets and no clock: the I/O layer calls :meth:`Autopilot.handle` with each decoded
message and the link it came on, and :meth:`Autopilot.tick` (or :meth:`advance` then
:meth:`send_due`) at the physics rate with the simulated time. The flight
(:mod:`sim_bridge.flight`) decides, the MAVLink handler (:mod:`sim_bridge.mavlink_handler`)
talks; every difference between autopilots is the persona's.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np

from sim_bridge import telemetry
from sim_bridge.faults import Faults
from sim_bridge.flight import Flight, SimAutopilotSettings
from sim_bridge.mavlink import Encoder, Message
from sim_bridge.mavlink_handler import Link, MavlinkHandler
from sim_bridge.modes import FlightMode
from sim_bridge.personas.base import Persona
from sim_bridge.vehicle import VehicleState
from swarm_common.geodesy import GeoPoint


class Autopilot:
    """A PX4 or ArduCopter as seen on its MAVLink links."""

    def __init__(
        self, sysid: int, persona: Persona, home: GeoPoint, settings: SimAutopilotSettings,
        now: float,
    ) -> None:  # fmt: skip
        self.sysid = sysid
        self.counters: Counter[str] = Counter()
        self.faults = Faults()
        self.flight = Flight(
            sysid, persona, home, settings, self.faults, self.counters, events=self, now=now
        )
        self.mavlink = MavlinkHandler(sysid, self.flight, self.counters, now)

    # ------------------------------------------------------------- what others read
    @property
    def persona(self) -> Persona:
        return self.flight.persona

    @property
    def home(self) -> GeoPoint:
        return self.flight.home

    @property
    def params(self) -> dict[str, float]:
        return self.flight.params

    @property
    def state(self) -> VehicleState:
        return self.flight.state

    @property
    def mode(self) -> FlightMode:
        return self.flight.mode

    @property
    def armed(self) -> bool:
        return self.flight.armed

    @property
    def ready(self) -> bool:
        return self.flight.ready

    @property
    def last_setpoint(self) -> float:
        return self.flight.last_setpoint

    @property
    def links(self) -> dict[str, Link]:
        return self.mavlink.links

    @property
    def encoder(self) -> Encoder:
        """Packs this autopilot's messages (system id, component, sequence numbers)."""
        return self.mavlink.encoder

    def reported_pos(self) -> np.ndarray:
        return self.flight.reported_pos()

    def set_geodetic(self, geo: GeoPoint, now: float) -> None:
        """The reported position in WGS-84 for step ``now`` (the fleet's batch conversion)."""
        self.flight.set_geodetic(geo.lat_deg, geo.lon_deg, geo.alt_m, now)

    # ----------------------------------------------------------------- flight events
    def statustext(self, text: str, severity: int) -> None:
        self.mavlink.statustext(text, severity)

    def mode_changed(self) -> None:
        self.mavlink.mode_changed()

    # ---------------------------------------------------------------- links and time
    def add_link(
        self, name: str, streams: telemetry.Streams, send: Callable[[Message], None]
    ) -> None:
        self.mavlink.add_link(name, streams, send)

    def remove_link(self, name: str) -> None:
        self.mavlink.remove_link(name)

    def handle(self, msg: Message, link: str, now: float) -> None:
        """React to one decoded message that arrived on ``link``."""
        self.mavlink.handle(msg, link, now)

    def reboot(self, now: float) -> None:
        """Silent for ``reboot_time``, then boot afresh (in the air, it falls)."""
        self.mavlink.reboot(now)

    def tick(self, now: float, dt: float) -> None:
        """Advance physics by ``dt`` to ``now``, run the failsafes, send what is due."""
        self.advance(now, dt)
        self.send_due(now)

    def advance(self, now: float, dt: float) -> None:
        """Physics, failsafes and mode logic for one step (nothing sent but events)."""
        self.flight.advance(now, dt)

    def send_due(self, now: float) -> None:
        """Heartbeat and the telemetry due on each link at ``now``."""
        self.mavlink.send_due(now)


__all__ = ["Autopilot", "SimAutopilotSettings"]
