"""What a persona decides: the protocol quirks of one autopilot family, and nothing else."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from sim_bridge.mavlink import Message, mav
from sim_bridge.modes import FlightMode
from sim_bridge.realism import RealismNumbers

# POSITION_TARGET_TYPEMASK groups (a set bit means "ignore").
POS_BITS = 0b111
VEL_BITS = 0b111 << 3
ACC_BITS = 0b111 << 6
FORCE_SET = 512
YAW_IGNORE = 1024
YAW_RATE_IGNORE = 2048


@dataclass(frozen=True)
class Setpoint:
    """A decoded SET_POSITION_TARGET_*: what to fly, in the vehicle's local NED."""

    position: tuple[float, float, float] | None
    velocity: tuple[float, float, float] | None
    yaw: float | None
    yaw_rate: float | None
    frame: int


@dataclass(frozen=True)
class Param:
    """A parameter's default and MAVLink type (REAL32 = 9, INT32 = 6, INT16 = 4, INT8 = 2)."""

    default: float
    kind: int = mav.MAV_PARAM_TYPE_REAL32


INTEGER_KINDS = frozenset(
    {
        mav.MAV_PARAM_TYPE_UINT8, mav.MAV_PARAM_TYPE_INT8, mav.MAV_PARAM_TYPE_UINT16,
        mav.MAV_PARAM_TYPE_INT16, mav.MAV_PARAM_TYPE_UINT32, mav.MAV_PARAM_TYPE_INT32,
    }
)  # fmt: skip


@dataclass(frozen=True)
class Firmware:
    """What AUTOPILOT_VERSION says of the software: versions (major, minor, patch), the
    first 8 bytes of the flight stack's git hash, the board's vendor and product ids."""

    flight: tuple[int, int, int]
    middleware: tuple[int, int, int] | None
    git_hash: bytes
    vendor_id: int
    product_id: int


def version_word(v: tuple[int, int, int] | None) -> int:
    """A version as AUTOPILOT_VERSION carries it: major, minor, patch, type (255 official)."""
    if v is None:
        return 0
    return (v[0] << 24) | (v[1] << 16) | (v[2] << 8) | mav.FIRMWARE_VERSION_TYPE_OFFICIAL


class Persona(ABC):
    """Everything one autopilot family does differently: wire encodings, refusal results,
    parameters, stream defaults, and the flight rules that differ (asked by
    :mod:`sim_bridge.flight`; nothing outside the personas asks which autopilot it is)."""

    name: str  # the fleet file's name for it; for display, never for behaviour
    autopilot: int  # HEARTBEAT.autopilot
    arm_refused: int  # MAV_RESULT when arming checks fail
    mode_refused: int  # MAV_RESULT when a mode change or takeoff is refused
    boot_mode: FlightMode
    ready_after: float  # default seconds from boot until the position estimate is ready
    gps_share: float  # share of ready_after until a 3D GPS fix (then the estimator settles)
    modes_need_estimate: bool  # position modes refused until the estimate is ready (else: fix)
    firmware: ClassVar[Firmware]
    # Parameters the simulation reads (each in sim_bridge.param_ranges, settable from the
    # fleet file), and those only listed, as a real autopilot's, for ground stations.
    params: ClassVar[dict[str, Param]]
    listed_params: ClassVar[dict[str, Param]]
    sysid_params: ClassVar[tuple[str, ...]]  # parameters that hold the system id
    # Its parameters as a file over MAVLink FTP (@PARAM/param.pck, sim_bridge.param_file).
    param_file: ClassVar[bool] = False
    # Message types this autopilot does not handle (e.g. PX4: REQUEST_DATA_STREAM).
    ignored_messages: ClassVar[frozenset[str]] = frozenset()
    # Default telemetry rates (message id → Hz) of the API link, the GCS link and a
    # TCP (serial-like) client; empty: nothing but HEARTBEAT until a client asks.
    api_stream_hz: ClassVar[dict[int, float]]
    gcs_stream_hz: ClassVar[dict[int, float]]
    serial_stream_hz: ClassVar[dict[int, float]]
    # Flight rules that differ.
    guided_takeoff: bool  # NAV_TAKEOFF only armed, landed, in OFFBOARD; ends in OFFBOARD
    offboard_entry_holds: bool  # entering OFFBOARD drops the last setpoint (hold first)
    disarms_on_touchdown: bool  # disarm the moment LAND touches down
    # DO_REPOSITION: the mode it flies in (its CHANGE_MODE flag switches to it) and, when
    # strict (ArduPilot), DENIED outside that mode without the flag and without a whole
    # point; else (PX4) an unset (NaN) latitude, longitude or altitude keeps the current one
    # and outside that mode without the flag the command is ACCEPTED and nothing done.
    reposition_mode: FlightMode
    reposition_strict: bool
    # Take-off drift and tracking error when the fleet switches realism on (sim_bridge.realism).
    realism: ClassVar[RealismNumbers] = RealismNumbers()

    def all_params(self) -> dict[str, Param]:
        """Every parameter this autopilot lists (the simulated ones first)."""
        return {**self.params, **self.listed_params}

    def initial_params(self, sysid: int) -> dict[str, float]:
        """Parameter values at boot for system id ``sysid``."""
        values = {name: p.default for name, p in self.all_params().items()}
        for key in self.sysid_params:
            values[key] = sysid
        return values

    @abstractmethod
    def prearm_text(self, reason: str) -> str:
        """The STATUSTEXT an arming refusal sends; ``reason`` is "gps", "position",
        "motors", "battery" or "failsafe" (:meth:`sim_bridge.flight.Flight.arm_blocker`)."""

    @abstractmethod
    def mode_refused_text(self, mode: FlightMode) -> str:
        """The STATUSTEXT a refused mode change sends."""

    @abstractmethod
    def accepts_setpoint(self, mode: FlightMode) -> bool:
        """Is a SET_POSITION_TARGET_* taken (stored, counted as proof of life) in ``mode``?"""

    @abstractmethod
    def takeoff_altitude(
        self, p7: float, home_alt: float, params: dict[str, float]
    ) -> float | None:
        """Height above home NAV_TAKEOFF with param 7 climbs to; None: the command is DENIED."""

    @abstractmethod
    def default_takeoff_altitude(self, params: dict[str, float]) -> float:
        """Height above home of a takeoff entered as a mode, with no height given."""

    @abstractmethod
    def land_speed(self, params: dict[str, float]) -> float:
        """Descent speed when landing, m/s."""

    @abstractmethod
    def rtl_altitude(self, params: dict[str, float]) -> float:
        """Height above home RTL climbs to and returns at, m."""

    @abstractmethod
    def offboard_loss_timeout(self, params: dict[str, float]) -> float | None:
        """Seconds without a setpoint after which OFFBOARD is refused and left (the
        :meth:`offboard_loss_mode` failsafe); None: no such rule."""

    @abstractmethod
    def offboard_loss_mode(self, params: dict[str, float]) -> FlightMode:
        """The mode the offboard-loss failsafe switches to."""

    @abstractmethod
    def velocity_timeout(self, params: dict[str, float]) -> float | None:
        """Seconds after which a velocity-only setpoint is dropped and the vehicle holds;
        None: it is flown until replaced."""

    def gcs_sysid(self, params: dict[str, float]) -> int | None:
        """The system id whose HEARTBEATs feed the GCS failsafe (None: no such failsafe)."""
        return None

    def gcs_failsafe(self, params: dict[str, float]) -> tuple[float, FlightMode] | None:
        """(timeout s, mode) of the GCS-heartbeat failsafe, or None when it is off."""
        return None

    @abstractmethod
    def disarm_delay(self, params: dict[str, float], after_flight: bool) -> float:
        """Seconds idle on the ground before auto-disarm (0: never); ``after_flight``: it
        landed in LAND or RTL."""

    @abstractmethod
    def custom_mode(self, mode: FlightMode) -> int:
        """HEARTBEAT.custom_mode for a mode."""

    @abstractmethod
    def mode_from_command(self, p1: float, p2: float, p3: float) -> FlightMode | None:
        """The mode DO_SET_MODE (params 1–3) asks for, or None if not one of ours."""

    def mode_from_custom(self, base_mode: int, custom_mode: int) -> FlightMode | None:
        """The mode a SET_MODE message asks for."""
        for mode in FlightMode:
            try:
                if self.custom_mode(mode) == custom_mode:
                    return mode
            except KeyError:
                continue
        return None

    @abstractmethod
    def base_mode(self, mode: FlightMode, armed: bool) -> int:
        """HEARTBEAT.base_mode."""

    @abstractmethod
    def system_status(self, ready: bool, armed: bool, in_air: bool, failsafe: bool) -> int:
        """HEARTBEAT.system_status."""

    @abstractmethod
    def decode_setpoint(self, msg: Message, yaw_now: float) -> Setpoint | None:
        """A SET_POSITION_TARGET_LOCAL_NED this autopilot would act on, else None."""

    @abstractmethod
    def capabilities(self) -> int:
        """AUTOPILOT_VERSION.capabilities."""

    @abstractmethod
    def message_interval(self, known: bool, interval_s: float | None) -> tuple[int, int]:
        """MAV_CMD_GET_MESSAGE_INTERVAL: the MESSAGE_INTERVAL.interval_us sent back, and the
        command's MAV_RESULT, for a message this autopilot ``known`` to build, streamed every
        ``interval_s`` on the link (None: not streamed)."""

    @abstractmethod
    def encode_param(self, value: float, kind: int) -> float:
        """The float that carries ``value`` in PARAM_VALUE (bytewise or C cast)."""

    @abstractmethod
    def decode_param(self, carried: float, kind: int) -> float:
        """The value a PARAM_SET float carries."""


def finite(*values: float) -> bool:
    """All values finite."""
    return all(math.isfinite(v) for v in values)


def velocity_of(msg: Message, limit: float, yaw: float | None) -> tuple[float, float, float] | None:
    """A setpoint's velocity: None if not finite or faster than ``limit`` on any axis;
    rotated from body (forward, right) by ``yaw`` when given."""
    if not finite(msg.vx, msg.vy, msg.vz) or max(abs(msg.vx), abs(msg.vy), abs(msg.vz)) > limit:
        return None
    vx, vy = float(msg.vx), float(msg.vy)
    if yaw is not None:
        vx, vy = rotate_yaw(vx, vy, yaw)
    return vx, vy, float(msg.vz)


def yaw_of(msg: Message, mask: int) -> tuple[float | None, float | None]:
    """(yaw, yaw rate) of a setpoint, each None when ignored by the mask or not finite."""
    yaw = None if mask & YAW_IGNORE or not math.isfinite(msg.yaw) else float(msg.yaw)
    rate = (
        None if mask & YAW_RATE_IGNORE or not math.isfinite(msg.yaw_rate) else float(msg.yaw_rate)
    )
    return yaw, rate


def rotate_yaw(x: float, y: float, yaw: float) -> tuple[float, float]:
    """Body (forward, right) to NED (north, east) by yaw only."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y
