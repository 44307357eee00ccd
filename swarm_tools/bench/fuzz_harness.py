"""The companion's driver and the simulator's autopilot fed one datagram at a time, no
sockets: what the coverage-guided campaign and the property tests drive.

:class:`DriverHarness` puts each datagram through the parser :class:`PinnedUdp` uses and
:meth:`MavlinkDriver.poll` (the message → Telemetry path) of a driver linked to a PX4
(system 1); :class:`SimHarness` puts it through :func:`sim_bridge.link.dispatch` into a
simulated autopilot (system 1, never ready, so never armed) and ticks it.
"""

from __future__ import annotations

import math
from typing import Any

from companion.autopilot.mavlink_driver import MavlinkDriver
from companion.config import AutopilotConfig
from sim_bridge import telemetry
from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.link import dispatch
from sim_bridge.modes import FlightMode
from sim_bridge.personas import PX4, ArduPilot, Setpoint
from sim_bridge.signing import VehicleSigning
from sim_bridge.wiretap import WireTap
from swarm_common.geodesy import GeoPoint
from swarm_common.mavlink_signing import datagram_parser, new_signing
from swarm_tools.bench.fuzz_frames import _encoder, mav

HOME = GeoPoint(47.397742, 8.545594, 488.0)
HOVER = Setpoint(None, (0.0, 0.0, 0.0), None, None, mav.MAV_FRAME_LOCAL_NED)
CLIMB = Setpoint(None, (0.0, 0.0, -2.0), None, None, mav.MAV_FRAME_LOCAL_NED)


class FrameConn:
    """A link returning the messages of fed datagrams, each parsed alone (as PinnedUdp)."""

    def __init__(self, sysid: int) -> None:
        self.mav = mav.MAVLink(self, srcSystem=sysid, srcComponent=191)
        self.signing = new_signing(None, 0)
        self.queue: list[Any] = []
        self.last_address = ("127.0.0.1", 1)
        self.unparsable = 0

    def feed(self, data: bytes) -> None:
        try:
            self.queue += datagram_parser(self.signing).parse_buffer(data) or []
        except Exception:  # PinnedUdp counts these as bad_data
            self.unparsable += 1

    def recv_msg(self) -> Any:
        return self.queue.pop(0) if self.queue else None

    def write(self, buf: bytes) -> None:
        pass

    def close(self) -> None:
        pass


class DriverHarness:
    """A driver (vehicle 0) that has heard its PX4's heartbeat; time moves 50 ms a datagram."""

    def __init__(self) -> None:
        self.now = 100.0
        cfg = AutopilotConfig(url="udpin:127.0.0.1:1")
        self.driver = MavlinkDriver(cfg, clock=lambda: self.now, vehicle=0)
        self.conn = FrameConn(1)
        self.driver.conn = self.conn
        hb = mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 1, 0, 4, 3)
        self.feed(bytes(hb.pack(_encoder(1))))

    def feed(self, data: bytes) -> None:
        self.conn.feed(data)
        self.now += 0.05
        self.driver.poll()


class SimHarness:
    """A simulated autopilot (system ``sysid``) with an api and a gcs link; ``key``: signing.

    On the ground it is never ready (so never armed); ``airborne``: a PX4 flying offboard
    at 5 m, kept there by a hover setpoint every tick (as its companion would)."""

    def __init__(self, ardupilot: bool = False, key: bytes | None = None,
                 airborne: bool = False, sysid: int = 1) -> None:  # fmt: skip
        persona = ArduPilot() if ardupilot else PX4()
        ready = 1.0 if airborne else 1e6
        self.ap = Autopilot(sysid, persona, HOME, SimAutopilotSettings(ready_after=ready), 0.0)
        for name in ("api", "gcs"):
            self.ap.add_link(name, telemetry.Streams({}, 50.0), lambda m: None)
        self.signing = VehicleSigning(key)
        self.tap = WireTap(16)
        self.now = 0.0
        self.airborne = airborne
        if airborne:
            self._tick(1.5, HOVER)
            self._tick(0.2, CLIMB)
            self.ap.flight.set_mode(FlightMode.OFFBOARD, "harness")
            self.ap.flight.request_arm(True, False)
            while self.ap.state.pos[2] > -5.0:
                self._tick(0.05, CLIMB)
        self.armed = self.ap.armed

    def _tick(self, seconds: float, setpoint: Setpoint | None) -> None:
        for _ in range(round(seconds / 0.05)):
            self.now += 0.05
            if setpoint is not None:
                self.ap.flight.take_setpoint(setpoint, self.now)
            self.ap.tick(self.now, 0.05)

    def feed(self, data: bytes) -> None:
        parser = self.signing.parser("api")
        dispatch(parser, data, self.ap, self.tap, 0, "api", self.now, self.signing)
        self._tick(0.05, HOVER if self.airborne else None)
        assert self.ap.armed == self.armed, "a fuzzed frame armed or disarmed the vehicle"
        assert all(math.isfinite(x) for x in (*self.ap.state.pos, *self.ap.state.vel))
