"""What the daemon needs of an autopilot link, whatever the driver behind it.

Both drivers (pymavlink's :class:`~companion.autopilot.mavlink_driver.MavlinkDriver` and
:class:`~companion.autopilot.mavsdk_driver.MavsdkDriver`) implement :class:`Autopilot`;
mypy checks it. Like MAVSDK's Action with its ActionResult, a :class:`Request` is started
at once and its :class:`CommandResult` read later, so a command waiting for its answer
never stalls the setpoint stream. Everything that differs between PX4 and ArduPilot lives
in one :class:`~companion.autopilot.profiles.AutopilotProfile` each, never in a driver or
in the daemon.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from companion.autopilot.profiles import AutopilotProfile


class FlightMode(Enum):
    """The autopilot's mode as the daemon cares about it, the same for every autopilot."""

    UNKNOWN = "unknown"  # no heartbeat yet, or a mode the profile does not name
    OFFBOARD = "offboard"  # PX4 OFFBOARD, ArduPilot GUIDED: our setpoints fly it
    HOLD = "hold"  # PX4 AUTO.LOITER, ArduPilot BRAKE or LOITER
    TAKEOFF = "takeoff"
    LAND = "land"
    RETURN = "return"
    MANUAL = "manual"  # a pilot flies it
    OTHER = "other"


class LandedState(Enum):
    """MAV_LANDED_STATE, numbered as MAVLink numbers it."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Request(Enum):
    """What the daemon asks of the autopilot; each has at most one attempt under way."""

    OFFBOARD = "offboard"
    HOLD = "hold"
    ARM = "arm"
    TAKEOFF = "takeoff"
    LAND = "land"
    RETURN = "return"


class CommandResult(Enum):
    """The outcome of a request (MAV_RESULT's verdicts, plus the two a link itself gives)."""

    ACCEPTED = "accepted"
    TEMPORARILY_REJECTED = "temporarily_rejected"
    DENIED = "denied"
    UNSUPPORTED = "unsupported"
    FAILED = "failed"
    CANCELLED = "cancelled"
    NO_ANSWER = "no_answer"  # no acknowledgement after every retry
    NOT_SENT = "not_sent"  # refused before it left (no link, or the driver's own refusal)


@dataclass
class Telemetry:
    """The newest of what the autopilot reported, with the monotonic time it arrived."""

    received: float = -math.inf  # when the newest position arrived
    lag: float = 0.0  # s it arrived later than the link's usual latency (its own stamps)
    lat: float = math.nan
    lon: float = math.nan
    alt: float = math.nan  # m AMSL
    vel: tuple[float, float, float] = (math.nan, math.nan, math.nan)  # NED m/s
    heartbeat_at: float = -math.inf
    heard_at: float = -math.inf  # when anything of the autopilot's last arrived (the link)
    armed: bool = False
    mode: FlightMode = FlightMode.UNKNOWN
    landed: LandedState = LandedState.UNDEFINED
    ready: bool = False  # the autopilot's own verdict: it would arm now
    not_ready_because: str = "no heartbeat yet"  # why not, in the autopilot's words if given
    battery_v: float = math.nan  # V, the whole pack
    battery_pct: float = math.nan  # % of charge remaining
    gps_fix: int = -1  # GPS_FIX_TYPE (0 no GPS, 1 no fix, 3 3D fix, 6 RTK fixed); -1 unknown
    gps_sats: int = -1  # satellites visible; -1 unknown

    @property
    def in_offboard(self) -> bool:
        return self.mode is FlightMode.OFFBOARD


@dataclass(frozen=True)
class EntryStep:
    """One tick's share of taking the vehicle from the ground into offboard flight.

    ``request``: the command to start now (None: nothing left to ask); ``stream``: send the
    climb setpoint this tick (PX4 wants setpoints before it accepts OFFBOARD; ArduPilot's
    own take-off climbs); ``label``: what the tick log calls the step.
    """

    request: Request | None
    stream: bool
    label: str


class Autopilot(Protocol):
    """One vehicle's autopilot over one link; single-threaded, non-blocking calls."""

    telemetry: Telemetry
    counters: Counter[str]

    @property
    def profile(self) -> AutopilotProfile:
        """What kind of autopilot answers (the Unknown profile before its heartbeat)."""
        ...

    @property
    def connected(self) -> bool:
        """A heartbeat arrived within the link timeout."""
        ...

    def open(self) -> None:
        """(Re)open the link; raises ValueError with a clear message for a bad URL."""
        ...

    def close(self) -> None: ...

    def fileno(self) -> int | None:
        """A descriptor to wait on for new telemetry, or None (the driver owns its I/O)."""
        ...

    def poll(self) -> None:
        """Take in what arrived, resend late commands, send our heartbeat when due."""
        ...

    def receive(self) -> None:
        """Only take in what arrived (between two ticks' :meth:`poll`): the telemetry."""
        ...

    def request(self, what: Request, value: float = math.nan) -> None:
        """Start ``what`` (``value``: the take-off height in m); its outcome comes later."""
        ...

    def pending(self, what: Request) -> bool:
        """An attempt at ``what`` is waiting for its answer."""
        ...

    def result(self, what: Request) -> CommandResult | None:
        """The outcome of the last finished attempt at ``what`` (None: none finished)."""
        ...

    def send_velocity(self, vn: float, ve: float, vd: float) -> None:
        """A velocity setpoint, NED m/s, yaw as configured."""
        ...
