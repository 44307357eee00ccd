"""What one kind of autopilot needs of the companion: modes, readiness, streams, entry.

A profile is pure (numbers in, numbers out): the drivers feed it what the autopilot
reported and send what it returns. MAVLink numbers are spelled out here, from
``common.xml`` (see /work/shared/reference/mavlink.md §0), so no profile needs pymavlink.
"""

from __future__ import annotations

import math
import struct
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import Literal

from companion.autopilot.interface import EntryStep, FlightMode, Request, Telemetry

MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

MSG_SYS_STATUS = 1
MSG_GPS_RAW_INT = 24
MSG_ATTITUDE = 30
MSG_LOCAL_POSITION_NED = 32
MSG_GLOBAL_POSITION_INT = 33
MSG_HOME_POSITION = 242
MSG_EXTENDED_SYS_STATE = 245

# MAV_PARAM_TYPE
PARAM_INT8 = 2
PARAM_INT16 = 4
PARAM_INT32 = 6
PARAM_REAL32 = 9
_INTEGER_TYPES = frozenset({1, 2, 3, 4, 5, 6})  # UINT8 … INT32

CompanionLoss = Literal["hold", "land"]
"""What the autopilot is configured to do when the companion falls silent."""

SENSOR_GPS = 32  # MAV_SYS_STATUS_SENSOR_GPS
SENSOR_PREARM_CHECK = 268435456  # MAV_SYS_STATUS_PREARM_CHECK


@dataclass(frozen=True)
class MavCommand:
    """One COMMAND_LONG: the MAV_CMD and its seven params (unset ones 0 or NaN)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]


def command(cmd: int, *params: float) -> MavCommand:
    """A :class:`MavCommand` with the params given, the rest 0."""
    p = (*params, *([0.0] * (7 - len(params))))
    return MavCommand(cmd, (p[0], p[1], p[2], p[3], p[4], p[5], p[6]))


@dataclass(frozen=True)
class Health:
    """The autopilot's own health report, as either driver can read it.

    pymavlink: SYS_STATUS ``onboard_control_sensors_health`` bits and GPS_RAW_INT
    ``fix_type``; MAVSDK: ``Telemetry.health()`` (``is_armable`` is the PREARM_CHECK bit,
    ``is_global_position_ok`` the GPS bit) and ``gps_info().fix_type``.
    """

    reported: bool = False  # any health report arrived yet
    prearm_ok: bool = False
    gps_ok: bool = False
    gps_fix: int = 0  # GPS_FIX_TYPE: 3 = 3D

    @classmethod
    def from_sys_status(cls, sensors_health: int, gps_fix: int) -> Health:
        return cls(
            True, bool(sensors_health & SENSOR_PREARM_CHECK), bool(sensors_health & SENSOR_GPS),
            gps_fix,
        )  # fmt: skip


@dataclass(frozen=True)
class StreamPlan:
    """What to ask the autopilot to stream: ArduPilot's REQUEST_DATA_STREAM groups
    (MAV_DATA_STREAM id → Hz), then exact SET_MESSAGE_INTERVAL rates (message id → Hz;
    what the daemon does not read turned down), then one-off REQUEST_MESSAGEs."""

    data_streams: dict[int, float] = field(default_factory=dict)
    message_rates: dict[int, float] = field(default_factory=dict)
    request_once: tuple[int, ...] = ()


# What the daemon reads, at the rates it needs; what it does not read, turned down so that
# parsing it costs nothing (PX4's onboard link streams ATTITUDE at 100 Hz).
MESSAGE_RATES = {
    MSG_GLOBAL_POSITION_INT: 50.0,  # PX4's onboard rate; autopilot.position_rate_hz sets it
    MSG_SYS_STATUS: 2.0,
    MSG_EXTENDED_SYS_STATE: 5.0,
    MSG_GPS_RAW_INT: 2.0,
    MSG_ATTITUDE: 2.0,
    MSG_LOCAL_POSITION_NED: 2.0,
}


def with_position_rate(plan: StreamPlan, hz: float) -> StreamPlan:
    """``plan`` with the position the daemon reads (GLOBAL_POSITION_INT) asked for at ``hz``
    (``autopilot.position_rate_hz``; the profiles' own rate is :data:`MESSAGE_RATES`')."""
    return replace(plan, message_rates={**plan.message_rates, MSG_GLOBAL_POSITION_INT: hz})


class AutopilotProfile(ABC):
    """Everything that differs between kinds of autopilot, and nothing else."""

    name: str

    @abstractmethod
    def command_for(self, what: Request, value: float = math.nan) -> MavCommand | None:
        """The COMMAND_LONG for ``what`` (``value``: take-off height, m); None: refused."""

    @abstractmethod
    def flight_mode(self, base_mode: int, custom_mode: int) -> FlightMode:
        """HEARTBEAT (base_mode, custom_mode) → our mode."""

    @abstractmethod
    def readiness(self, health: Health) -> tuple[bool, str]:
        """Would it arm now, by its own reports; and if not, why not ("" when ready)."""

    @abstractmethod
    def streams(self) -> StreamPlan:
        """The telemetry to ask for once the link is up."""

    @abstractmethod
    def entry_step(self, t: Telemetry) -> EntryStep:
        """One CLIMB tick's share of getting from the ground into offboard flight."""

    def companion_loss_params(
        self, policy: CompanionLoss, companion_sysid: int
    ) -> dict[str, float]:
        """The parameters to set (in this order) before arming, so that a silent companion
        leaves the vehicle doing ``policy``; ``companion_sysid``: the system id our
        heartbeats carry. None by default (an autopilot we do not know is not flown)."""
        return {}

    def param_type(self, name: str) -> int:
        """The MAV_PARAM_TYPE of one of :meth:`companion_loss_params`' parameters."""
        return PARAM_REAL32

    def encode_param(self, name: str, value: float) -> tuple[float, int]:
        """The float PARAM_SET carries for ``value``, and its MAV_PARAM_TYPE (C cast)."""
        return float(value), self.param_type(name)

    def decode_param(self, carried: float, mav_type: int) -> float:
        """The value a PARAM_VALUE float carries (C cast)."""
        return float(carried)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name}>"


def param_matches(wanted: float, got: float) -> bool:
    """A read-back value is the one set (within float32 rounding)."""
    return math.isfinite(got) and abs(got - wanted) <= 1e-5 * max(1.0, abs(wanted))


def bytewise_int(value: float) -> float:
    """An integer carried bytewise in PARAM_SET's float (PX4's encoding)."""
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def int_of_bytewise(carried: float) -> float:
    """The integer a bytewise-encoded float carries."""
    return float(struct.unpack("<i", struct.pack("<f", carried))[0])


def is_integer_type(mav_type: int) -> bool:
    return mav_type in _INTEGER_TYPES


def arm() -> MavCommand:
    return command(MAV_CMD_COMPONENT_ARM_DISARM, 1)


def takeoff(height: float) -> MavCommand:
    return command(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, height)


def land() -> MavCommand:
    return command(MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)


def return_to_launch() -> MavCommand:
    return command(MAV_CMD_NAV_RETURN_TO_LAUNCH)


def standard_command(
    what: Request, value: float, offboard: tuple[float, ...], hold: tuple[float, ...]
) -> MavCommand:
    """The COMMAND_LONG for ``what`` on an autopilot whose offboard and hold modes are set
    by DO_SET_MODE with the custom-mode ``offboard`` and ``hold`` params; the rest are
    MAVLink's own commands."""
    if what is Request.OFFBOARD:
        return command(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *offboard)
    if what is Request.HOLD:
        return command(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *hold)
    if what is Request.ARM:
        return arm()
    if what is Request.TAKEOFF:
        return takeoff(value)
    if what is Request.LAND:
        return land()
    return return_to_launch()
