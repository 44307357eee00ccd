"""The autopilot link over MAVSDK (the ``mavsdk`` package): the same :class:`Autopilot`
interface as the pymavlink driver, selected with ``autopilot.driver: mavsdk``.

MAVSDK owns the MAVLink connection, its own heartbeat and the 20 Hz setpoint stream.
Requests are started with the plugins' ``*_async`` calls, so none blocks a tick; their
outcome (an ``ActionResult`` or ``OffboardResult``) is kept as a :class:`CommandResult`.
Own position is taken from MAVSDK's position subscription, so its age is known; with
``autopilot.tlog`` the link is logged (:mod:`~companion.autopilot.mavsdk_tlog`). The
profile (from ``System.autopilot_type()``) decides readiness, which streams to ask for and
which requests to refuse; MAVSDK itself knows each autopilot's mode numbers.

MAVSDK's position has no stamp and MAVSDK does not tell a rebooted autopilot from one that
went on, so GLOBAL_POSITION_INT's ``time_boot_ms`` is read through its MavlinkDirect plugin:
the stamps give ``telemetry.lag`` as the pymavlink driver's do (MAVSDK's position is that
message's), and one stepping back (:attr:`ReportLag.rebooted`) means a new boot, which has
none of the streams or companion-loss parameters this link set; both are set again (counted
``autopilot_rebooted``) before it counts as ready. Positions that stop while the link lives
(a reboot on an autopilot that streams nothing unasked, a request lost) make the driver
ask for the streams again (``streams_requested_again``), as the pymavlink driver does.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.enums import ForwardingOption
from mavsdk.plugins.action import Action
from mavsdk.plugins.mavlink_direct import MavlinkDirect
from mavsdk.plugins.offboard import Offboard, VelocityNedYaw
from mavsdk.plugins.param import Param, ParamError
from mavsdk.plugins.telemetry import FlightMode as SdkMode
from mavsdk.plugins.telemetry import Telemetry as MavsdkTelemetry

from companion.autopilot.failsafe_setup import RETRY_AFTER_REFUSAL
from companion.autopilot.interface import (
    Autopilot,
    CommandResult,
    FlightMode,
    LandedState,
    Request,
    Telemetry,
)
from companion.autopilot.mavsdk_tlog import MavsdkTlog
from companion.autopilot.profiles import UNIDENTIFIED, AutopilotProfile, Health, profile_named
from companion.autopilot.profiles.base import (
    MSG_ATTITUDE,
    MSG_EXTENDED_SYS_STATE,
    MSG_GLOBAL_POSITION_INT,
    MSG_GPS_RAW_INT,
    MSG_LOCAL_POSITION_NED,
    MSG_SYS_STATUS,
    is_integer_type,
    param_matches,
    with_position_rate,
)
from companion.autopilot.report_lag import ReportLag
from companion.autopilot.statustext import AutopilotTexts, mav_severity_of_mavsdk
from companion.autopilot.yaw import yaw_for
from companion.config import AutopilotConfig

_RESULT = {  # MAVSDK's ActionResult / OffboardResult names → ours (anything else: FAILED)
    "SUCCESS": CommandResult.ACCEPTED,
    "BUSY": CommandResult.TEMPORARILY_REJECTED,
    "COMMAND_DENIED": CommandResult.DENIED,
    "COMMAND_DENIED_LANDED_STATE_UNKNOWN": CommandResult.DENIED,
    "COMMAND_DENIED_NOT_LANDED": CommandResult.DENIED,
    "UNSUPPORTED": CommandResult.UNSUPPORTED,
    "TIMEOUT": CommandResult.NO_ANSWER,
    "NO_SYSTEM": CommandResult.NOT_SENT,
    "CONNECTION_ERROR": CommandResult.NOT_SENT,
    "NO_SETPOINT_SET": CommandResult.NOT_SENT,
}
log = logging.getLogger(__name__)

_MODE = {
    SdkMode.UNKNOWN: FlightMode.UNKNOWN,
    SdkMode.OFFBOARD: FlightMode.OFFBOARD,
    SdkMode.HOLD: FlightMode.HOLD,
    SdkMode.TAKEOFF: FlightMode.TAKEOFF,
    SdkMode.LAND: FlightMode.LAND,
    SdkMode.RETURN_TO_LAUNCH: FlightMode.RETURN,
    SdkMode.MANUAL: FlightMode.MANUAL,
    SdkMode.ALTCTL: FlightMode.MANUAL,
    SdkMode.POSCTL: FlightMode.MANUAL,
    SdkMode.ACRO: FlightMode.MANUAL,
    SdkMode.STABILIZED: FlightMode.MANUAL,
    SdkMode.RATTITUDE: FlightMode.MANUAL,
}
_RATE_SETTER = {  # a message the profile asks for → the Telemetry setter that asks for it
    MSG_GLOBAL_POSITION_INT: "set_rate_position_async",
    MSG_SYS_STATUS: "set_rate_health_async",
    MSG_GPS_RAW_INT: "set_rate_gps_info_async",
    MSG_EXTENDED_SYS_STATE: "set_rate_landed_state_async",
    MSG_ATTITUDE: "set_rate_attitude_euler_async",
    MSG_LOCAL_POSITION_NED: "set_rate_position_velocity_ned_async",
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


def _ignore(*_: Any) -> None:
    """A callback for results nobody waits on."""


@dataclass
class MavsdkDriver:
    """One autopilot through MAVSDK's System, Telemetry, Action and Offboard plugins."""

    cfg: AutopilotConfig
    clock: Callable[[], float] = time.monotonic
    telemetry: Telemetry = field(default_factory=Telemetry)
    counters: Counter[str] = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self._sdk: Any = None
        self._system: Any = None
        self._tel: Any = None
        self._action: Any = None
        self._offboard: Any = None
        self._profile: AutopilotProfile = UNIDENTIFIED
        self._kind: str | None = None  # MAVSDK's name for the autopilot
        self._streams_requested = False
        self._streams_at = -math.inf  # when the streams were last asked for
        self._lock = threading.Lock()
        self._pending: set[Request] = set()
        self._results: dict[Request, CommandResult] = {}
        self._yaw_deg = math.nan
        self._setpoint_set = False
        self._position_at = -math.inf
        self._param: Any = None
        self._failsafe_thread: threading.Thread | None = None
        self._failsafe_done = False
        self._failsafe_why = "configuring failsafe"
        self._failsafe_retry_at = -math.inf
        self._tlog: MavsdkTlog | None = None  # with ``autopilot.tlog``
        self._direct: Any = None  # MavlinkDirect: the positions' boot-time stamps
        self._boot_clock = ReportLag()  # lag and reboots (MAVSDK's thread, locked)
        self._rebooted_at: float | None = None  # the stamp a reboot was seen at, for poll
        self._failsafe_round = 0  # a round begun before a reboot must not count after it
        self.texts = AutopilotTexts(f"autopilot {self.cfg.system_id or '?'}")  # its STATUSTEXTs

    @property
    def profile(self) -> AutopilotProfile:
        return self._profile

    # ------------------------------------------------------------------ connection
    def open(self) -> None:
        """(Re)open the link; a URL MAVSDK cannot express raises one clear ValueError."""
        self.close()
        url = mavsdk_url(self.cfg.url)
        config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        config.system_id = self.cfg.system_id or 1
        config.component_id = self.cfg.component_id
        self._sdk = Mavsdk(config)
        if self.cfg.tlog:
            self._sdk.add_any_connection_with_forwarding(url, ForwardingOption.ON)
            self._tlog = MavsdkTlog(self._sdk, self.cfg.tlog)
            if self.cfg.system_id is not None:
                self._tlog.claim(self.cfg.system_id)
        else:
            self._sdk.add_any_connection(url)

    def close(self) -> None:
        if self._failsafe_thread is not None:
            self._failsafe_thread.join(10.0)  # its blocking calls use the system
            self._failsafe_thread = None
        if self._sdk is not None:
            self._sdk.destroy()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        self._sdk = self._system = self._tel = self._action = self._offboard = None
        self._direct, self._boot_clock, self._rebooted_at = None, ReportLag(), None
        self._param, self._failsafe_done = None, False
        self._profile, self._kind, self._streams_requested = UNIDENTIFIED, None, False
        self._setpoint_set = False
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
                self._param = Param(system)
                self._tel.subscribe_position(self._on_position)
                self._tel.subscribe_status_text(self._on_status_text)
                self._direct = MavlinkDirect(system)
                self._direct.subscribe_message("GLOBAL_POSITION_INT", self._on_stamped)
                self.texts.name = f"autopilot {system.get_system_id()}"
                if self._tlog is not None:
                    self._tlog.claim(system.get_system_id())
                return

    def _on_position(self, _position: Any, _user: Any) -> None:  # MAVSDK's thread
        self._position_at = self.clock()

    def _on_stamped(self, message: Any, _user: Any) -> None:  # MAVSDK's thread
        """A position's boot-time stamp; one stepping back is a reboot (told to :meth:`poll`)."""
        try:
            stamp = float(json.loads(message.fields_json)["time_boot_ms"]) / 1000.0
        except (ValueError, KeyError, TypeError, AttributeError):
            return  # a field MAVSDK could not give: no stamp, nothing learnt
        with self._lock:
            self._boot_clock.update(self.clock(), stamp)
            if self._boot_clock.rebooted:
                self._rebooted_at = stamp

    def _after_reboot(self) -> None:
        """The autopilot rebooted: ask for the streams and set the parameters again."""
        with self._lock:
            stamp, self._rebooted_at = self._rebooted_at, None
        if stamp is None:
            return
        self.counters["autopilot_rebooted"] += 1
        log.warning(
            "%s rebooted (its clock went back to %.1f s): streams and "
            "companion-loss parameters are set again", self.texts.name, stamp,
        )  # fmt: skip
        self._streams_requested = False
        self._failsafe_done = False
        self._failsafe_round += 1
        self._failsafe_retry_at = -math.inf

    def _on_status_text(self, status: Any, _user: Any) -> None:  # MAVSDK's thread
        with self._lock:
            self.counters["statustext"] += 1
            self.texts.heard(
                str(status.text), mav_severity_of_mavsdk(int(status.type)), self.clock()
            )

    def fileno(self) -> None:
        """MAVSDK owns its sockets: nothing to wait on."""
        return None

    @property
    def connected(self) -> bool:
        return self._system is not None and bool(self._system.is_connected())

    # ---------------------------------------------------------------------- polling
    def receive(self) -> None:
        """As :meth:`poll` (MAVSDK's cache is read either way)."""
        self.poll()

    def poll(self) -> None:
        """Refresh the telemetry snapshot from MAVSDK's cache (no I/O of our own)."""
        if self._sdk is None:
            self.open()
        if self._system is None:
            self._find_system()
            if self._system is None:
                return
        kind = self._system.autopilot_type().name
        if kind != self._kind:  # MAVSDK knows it from the first heartbeat
            self._kind, self._profile = kind, profile_named(kind)
            self._streams_requested = False
            self._failsafe_done = False
        self._after_reboot()
        t, tel = self.telemetry, self._tel
        if self.connected:
            t.heartbeat_at = now = self.clock()
            quiet = now - max(self._position_at, self._streams_at) > self.cfg.link_timeout
            if self._streams_requested and quiet:  # the link lives, no position comes
                self._streams_requested = False
                self.counters["streams_requested_again"] += 1
            if not self._streams_requested:
                self._request_streams()
        pos, vel = tel.position(), tel.velocity_ned()
        t.lat, t.lon, t.alt = pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m
        t.vel = (vel.north_m_s, vel.east_m_s, vel.down_m_s)
        t.received = self._position_at
        with self._lock:
            t.lag = self._boot_clock.lag  # the newest position's, from its own stamp
        t.armed = bool(tel.armed())
        t.landed = LandedState(int(tel.landed_state()))  # MAVSDK's numbering is MAVLink's
        t.mode = _MODE.get(tel.flight_mode(), FlightMode.OTHER)
        gps, battery = tel.gps_info(), tel.battery()
        t.gps_fix, t.gps_sats = int(gps.fix_type), int(gps.num_satellites)
        t.battery_v, t.battery_pct = float(battery.voltage_v), float(battery.remaining_percent)
        h = tel.health()
        health = Health(True, bool(h.is_armable), bool(h.is_global_position_ok), t.gps_fix)
        t.ready, why = self._profile.readiness(health)
        with self._lock:
            t.not_ready_because = self.texts.explain(t.ready, why)
        self._configure_failsafe()
        if self._tlog is not None:
            self._tlog.flush()  # a tlog is for after a crash: keep it on disk
        if t.ready and not self._failsafe_done:
            t.ready = False  # never armed with the companion-loss behaviour unknown
            with self._lock:
                t.not_ready_because = self._failsafe_why

    # --------------------------------------------------------------------- failsafe
    def _configure_failsafe(self) -> None:
        """Set the profile's companion-loss parameters through MAVSDK's Param plugin, whose
        calls block (each with MAVSDK's own retries): in a thread, one round at a time."""
        busy = self._failsafe_thread is not None and self._failsafe_thread.is_alive()
        if self._failsafe_done or busy or not self.connected or self._param is None:
            return
        if self.clock() < self._failsafe_retry_at:
            return
        wanted = self._profile.companion_loss_params(
            self.cfg.on_companion_loss, self.cfg.system_id or 1
        )
        self._failsafe_thread = threading.Thread(
            target=self._set_params,
            args=(wanted, self._profile, self._param, self._failsafe_round),
            daemon=True,
        )
        self._failsafe_thread.start()

    def _set_params(
        self, wanted: dict[str, float], profile: AutopilotProfile, param: Any, round_: int
    ) -> None:
        for name, value in wanted.items():  # in order: the profile's order matters
            with self._lock:
                self._failsafe_why = f"configuring failsafe: {name}"
            try:
                if is_integer_type(profile.param_type(name)):
                    param.set_param_int(name, int(value))
                    got = float(param.get_param_int(name))
                else:
                    param.set_param_float(name, value)
                    got = float(param.get_param_float(name))
                heard = f"it reads back {got:g}"
            except (ParamError, RuntimeError) as err:
                got, heard = math.nan, str(getattr(err, "result", err))
            if not param_matches(value, got):
                with self._lock:
                    self._failsafe_why = (
                        f"failsafe not configured: the autopilot did not take {name} = "
                        f"{value:g} ({heard}); retrying"
                    )
                self.counters["failsafe_param_refused"] += 1
                self._failsafe_retry_at = self.clock() + RETRY_AFTER_REFUSAL
                return
        self._failsafe_done = round_ == self._failsafe_round  # not if it rebooted meanwhile

    def _request_streams(self) -> None:
        """The profile's message rates, through MAVSDK's setters (SET_MESSAGE_INTERVAL);
        ArduPilot streams little unasked, health (SYS_STATUS) included."""
        plan = with_position_rate(self._profile.streams(), self.cfg.position_rate_hz)
        for msg_id, hz in plan.message_rates.items():
            setter = _RATE_SETTER.get(msg_id)
            if setter is not None:
                getattr(self._tel, setter)(hz, _ignore)
        self._streams_requested, self._streams_at = True, self.clock()

    # --------------------------------------------------------------------- commands
    def request(self, what: Request, value: float = math.nan) -> None:
        """Start ``what`` unless an attempt is under way; NOT_SENT at once when there is
        no system or the profile refuses it."""
        if self.pending(what):
            return
        if (
            self._action is None
            or self._offboard is None
            or not self.connected
            or self._profile.command_for(what, value) is None
        ):
            with self._lock:
                self._results[what] = CommandResult.NOT_SENT
            self.counters["command_not_sent"] += 1
            return
        if what is Request.OFFBOARD:
            if not self._setpoint_set:  # MAVSDK refuses start() with NO_SETPOINT_SET
                self.send_velocity(0.0, 0.0, 0.0)
            self._start(what, self._offboard.start_async)
        elif what is Request.HOLD:
            self._start(what, self._action.hold_async)
        elif what is Request.ARM:
            self._start(what, self._action.arm_async)
        elif what is Request.TAKEOFF:
            if math.isfinite(value):
                self._action.set_takeoff_altitude_async(value, _ignore)
            self._start(what, self._action.takeoff_async)
        elif what is Request.LAND:
            self._start(what, self._action.land_async)
        else:
            self._start(what, self._action.return_to_launch_async)

    def _start(self, what: Request, call: Callable[..., None]) -> None:
        with self._lock:
            self._pending.add(what)
            self._results.pop(what, None)

        def done(result: Any, _user: Any) -> None:  # MAVSDK's thread
            with self._lock:
                self._pending.discard(what)
                self._results[what] = _RESULT.get(result.name, CommandResult.FAILED)

        self.counters["commands_sent"] += 1
        call(done)

    def pending(self, what: Request) -> bool:
        with self._lock:
            return what in self._pending

    def result(self, what: Request) -> CommandResult | None:
        with self._lock:
            return self._results.get(what)

    def send_velocity(self, vn: float, ve: float, vd: float) -> None:
        """The setpoint MAVSDK streams at 20 Hz until the next one; yaw held or along it."""
        if self._offboard is None:
            return
        if not math.isfinite(self._yaw_deg) or not self.telemetry.in_offboard:
            heading = self._tel.heading().heading_deg
            self._yaw_deg = heading if math.isfinite(heading) else 0.0
        yaw = yaw_for(self.cfg.yaw, vn, ve)
        if yaw is not None:
            self._yaw_deg = math.degrees(yaw)
        try:
            self._offboard.set_velocity_ned(VelocityNedYaw(vn, ve, vd, self._yaw_deg))
            self._setpoint_set = True
            self.counters["setpoints_sent"] += 1
        except Exception:  # an OffboardError: MAVSDK refused it (no system); counted
            self.counters["setpoint_refused"] += 1


def _implements(driver: MavsdkDriver) -> Autopilot:
    return driver  # mypy checks that MavsdkDriver is an Autopilot
