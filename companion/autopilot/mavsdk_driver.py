"""The autopilot link over MAVSDK (the ``mavsdk`` package): the same interface as
:class:`companion.autopilot.mavlink_driver.MavlinkDriver`, selected with
``autopilot.driver: mavsdk``.

MAVSDK owns the MAVLink connection, its own heartbeat and the 20 Hz setpoint stream.
Commands are sent with the plugins' ``*_async`` calls, so none blocks a tick; their
outcome (an ``ActionResult`` or ``OffboardResult``) is kept under the MAVLink command it
stands for and mapped to a MAV_RESULT, as the pymavlink driver reports it. Own position
is taken from MAVSDK's position subscription, so its age is known.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.autopilot import Autopilot
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Offboard, VelocityNedYaw
from mavsdk.plugins.telemetry import FlightMode
from mavsdk.plugins.telemetry import Telemetry as MavsdkTelemetry
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.autopilot.mavlink_driver import Telemetry, yaw_for
from companion.config import AutopilotConfig

_RESULT = {  # MAVSDK's result → the MAV_RESULT the daemon logs (−1: no answer)
    "SUCCESS": mav.MAV_RESULT_ACCEPTED,
    "BUSY": mav.MAV_RESULT_TEMPORARILY_REJECTED,
    "COMMAND_DENIED": mav.MAV_RESULT_DENIED,
    "COMMAND_DENIED_LANDED_STATE_UNKNOWN": mav.MAV_RESULT_DENIED,
    "COMMAND_DENIED_NOT_LANDED": mav.MAV_RESULT_DENIED,
    "UNSUPPORTED": mav.MAV_RESULT_UNSUPPORTED,
    "TIMEOUT": -1,
}


def mavsdk_url(url: str) -> str:
    """A pymavlink connection string as MAVSDK spells it (``udpin:h:p`` → ``udpin://h:p``)."""
    if "://" in url:
        return url
    kind, _, rest = url.partition(":")
    if kind in ("udpin", "udpout", "udp"):
        return f"{'udpout' if kind == 'udpout' else 'udpin'}://{rest}"
    if kind in ("tcp", "tcpout"):
        return f"tcpout://{rest}"
    if url.startswith("/dev/"):  # /dev/ttyACM0,57600
        dev, _, baud = url.partition(",")
        return f"serial://{dev}:{baud or 57600}"
    raise ValueError(f"cannot express {url!r} as a MAVSDK connection URL")


@dataclass
class MavsdkDriver:
    """One autopilot through MAVSDK's System, Telemetry, Action and Offboard plugins."""

    cfg: AutopilotConfig
    clock: Any = time.monotonic
    telemetry: Telemetry = field(default_factory=Telemetry)
    counters: Counter[str] = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self.flavour: str | None = None
        self._sdk: Any = None
        self._system: Any = None
        self._tel: Any = None
        self._action: Any = None
        self._offboard: Any = None
        self._lock = threading.Lock()
        self._pending: set[int] = set()
        self._results: dict[int, int] = {}
        self._yaw_deg = math.nan
        self._position_at = -math.inf

    # ------------------------------------------------------------------ connection
    def open(self) -> None:
        self.close()
        config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        config.system_id = self.cfg.system_id or 1
        config.component_id = self.cfg.component_id
        self._sdk = Mavsdk(config)
        self._sdk.add_any_connection(mavsdk_url(self.cfg.url))

    def close(self) -> None:
        if self._sdk is not None:
            self._sdk.destroy()
        self._sdk = self._system = self._tel = self._action = self._offboard = None
        self.flavour = None
        with self._lock:
            self._pending.clear()

    def _find_system(self) -> None:
        for system in self._sdk.get_systems():
            wanted = self.cfg.system_id in (None, system.get_system_id())
            if wanted and system.has_autopilot():
                self._system = system
                self._tel = MavsdkTelemetry(system)
                self._action = Action(system)
                self._offboard = Offboard(system)
                self.flavour = (
                    "ardupilot" if system.autopilot_type() == Autopilot.ARDUPILOT else "px4"
                )
                if self.flavour == "ardupilot":  # it streams only what is asked for
                    for rate in (self._tel.set_rate_position, self._tel.set_rate_velocity_ned):
                        rate(20.0)
                    self._tel.set_rate_landed_state(5.0)
                self._tel.subscribe_position(self._on_position)
                return

    def _on_position(self, _position: Any, _user: Any) -> None:  # MAVSDK's thread
        self._position_at = self.clock()

    def fileno(self) -> None:
        """MAVSDK owns its sockets: nothing to wait on."""
        return None

    @property
    def connected(self) -> bool:
        return self._system is not None and bool(self._system.is_connected())

    def ready(self) -> bool:
        if self._tel is None:
            return False
        health = self._tel.health()
        return bool(health.is_armable and health.is_global_position_ok)

    # ---------------------------------------------------------------------- polling
    def poll(self) -> None:
        """Refresh the telemetry snapshot from MAVSDK's cache (no I/O of our own)."""
        if self._sdk is None:
            self.open()
        if self._system is None:
            self._find_system()
            if self._system is None:
                return
        t, tel = self.telemetry, self._tel
        if self.connected:
            t.heartbeat_at = self.clock()
        pos, vel = tel.position(), tel.velocity_ned()
        t.lat, t.lon, t.alt = pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m
        t.vel = (vel.north_m_s, vel.east_m_s, vel.down_m_s)
        t.received = self._position_at
        t.armed = bool(tel.armed())
        t.landed_state = int(tel.landed_state())  # MAVSDK's numbering is MAVLink's
        t.custom_mode = int(tel.flight_mode())  # a MAVSDK FlightMode here, not custom_mode

    # --------------------------------------------------------------------- commands
    def _start(self, command: int, call: Any, *args: Any) -> None:
        with self._lock:
            if command in self._pending:
                return
            self._pending.add(command)

        def done(result: Any, _user: Any) -> None:  # MAVSDK's thread
            with self._lock:
                self._pending.discard(command)
                self._results[command] = _RESULT.get(result.name, mav.MAV_RESULT_FAILED)

        self.counters["commands_sent"] += 1
        call(*args, done)

    def pending(self, command: int) -> bool:
        with self._lock:
            return command in self._pending

    def result(self, command: int) -> int | None:
        with self._lock:
            return self._results.get(command)

    def set_offboard(self) -> None:
        if self._offboard is not None:
            self._start(mav.MAV_CMD_DO_SET_MODE, self._offboard.start_async)

    def hold(self) -> None:
        if self._action is not None:
            self._start(mav.MAV_CMD_DO_SET_MODE, self._action.hold_async)

    def arm(self) -> None:
        if self._action is not None:
            self._start(mav.MAV_CMD_COMPONENT_ARM_DISARM, self._action.arm_async)

    def takeoff(self, height: float) -> None:
        if self._action is not None:
            self._action.set_takeoff_altitude_async(height, lambda *_: None)
            self._start(mav.MAV_CMD_NAV_TAKEOFF, self._action.takeoff_async)

    def land(self) -> None:
        if self._action is not None:
            self._start(mav.MAV_CMD_NAV_LAND, self._action.land_async)

    def return_home(self) -> None:
        if self._action is not None:
            self._start(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, self._action.return_to_launch_async)

    def in_offboard(self) -> bool:
        return self._tel is not None and self.telemetry.custom_mode == FlightMode.OFFBOARD

    def send_velocity(self, vn: float, ve: float, vd: float) -> None:
        """The setpoint MAVSDK streams at 20 Hz until the next one; yaw held or along it."""
        if self._offboard is None:
            return
        if not math.isfinite(self._yaw_deg) or not self.in_offboard():
            heading = self._tel.heading().heading_deg
            self._yaw_deg = heading if math.isfinite(heading) else 0.0
        yaw = yaw_for(self.cfg.yaw, vn, ve)
        if yaw is not None:
            self._yaw_deg = math.degrees(yaw)
        try:
            self._offboard.set_velocity_ned(VelocityNedYaw(vn, ve, vd, self._yaw_deg))
            self.counters["setpoints_sent"] += 1
        except Exception:  # an OffboardError: MAVSDK refused it (no system); counted
            self.counters["setpoint_refused"] += 1
