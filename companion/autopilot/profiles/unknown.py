"""Any other autopilot, or none heard yet: refuse to fly, and say why."""

from __future__ import annotations

import math

from companion.autopilot.interface import EntryStep, FlightMode, Request, Telemetry
from companion.autopilot.profiles.base import (
    MESSAGE_RATES,
    AutopilotProfile,
    Health,
    MavCommand,
    StreamPlan,
    land,
    return_to_launch,
)


class UnknownProfile(AutopilotProfile):
    """Modes we cannot name, so no OFFBOARD, HOLD, ARM or TAKEOFF: never guess ArduPilot.

    Only LAND and RETURN are sent (common MAV_CMDs, meaning the same everywhere).
    ``kind``: what the link called the autopilot (HEARTBEAT.autopilot, or MAVSDK's name);
    None before any heartbeat.
    """

    name = "unknown"

    def __init__(self, kind: int | str | None = None) -> None:
        self.kind = kind

    @property
    def why(self) -> str:
        if self.kind is None:
            return "no autopilot heartbeat yet"
        return f"autopilot type {self.kind} is not supported: refusing to fly"

    def command_for(self, what: Request, value: float = math.nan) -> MavCommand | None:
        if what is Request.LAND:
            return land()
        if what is Request.RETURN:
            return return_to_launch()
        return None

    def flight_mode(self, base_mode: int, custom_mode: int) -> FlightMode:
        return FlightMode.UNKNOWN

    def readiness(self, health: Health) -> tuple[bool, str]:
        return False, self.why

    def streams(self) -> StreamPlan:
        return StreamPlan({}, dict(MESSAGE_RATES), ())  # common MAVLink: we still see it

    def entry_step(self, t: Telemetry) -> EntryStep:
        return EntryStep(None, False, "refused: " + self.why)

    def __repr__(self) -> str:
        return f"<UnknownProfile {self.kind!r}>"
