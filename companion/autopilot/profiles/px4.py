"""PX4: custom_mode is (main << 16) | (sub << 24); readiness is its PREARM_CHECK bit."""

from __future__ import annotations

import math

from companion.autopilot.interface import EntryStep, FlightMode, Request, Telemetry
from companion.autopilot.profiles.base import (
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MESSAGE_RATES,
    MSG_HOME_POSITION,
    AutopilotProfile,
    Health,
    MavCommand,
    StreamPlan,
    arm,
    command,
    land,
    return_to_launch,
    takeoff,
)

MAV_AUTOPILOT_PX4 = 12
OFFBOARD = (6, 0)  # main, sub
HOLD = (4, 3)  # AUTO.LOITER
_AUTO = {2: FlightMode.TAKEOFF, 3: FlightMode.HOLD, 5: FlightMode.RETURN, 6: FlightMode.LAND}
_MANUAL_MAINS = {1, 2, 3, 5, 7, 8}  # MANUAL, ALTCTL, POSCTL, ACRO, STABILIZED, RATTITUDE


def custom_mode(main: int, sub: int) -> int:
    return (main << 16) | (sub << 24)


class Px4Profile(AutopilotProfile):
    """PX4 (HEARTBEAT.autopilot 12): OFFBOARD needs setpoints flowing before the switch."""

    name = "px4"
    mav_autopilot = MAV_AUTOPILOT_PX4

    def command_for(self, what: Request, value: float = math.nan) -> MavCommand | None:
        if what is Request.OFFBOARD:
            return command(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *OFFBOARD)
        if what is Request.HOLD:
            return command(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *HOLD)
        if what is Request.ARM:
            return arm()
        if what is Request.TAKEOFF:
            return takeoff(value)
        if what is Request.LAND:
            return land()
        return return_to_launch()

    def flight_mode(self, base_mode: int, custom_mode: int) -> FlightMode:
        if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return FlightMode.UNKNOWN
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        if (main, sub) == OFFBOARD:
            return FlightMode.OFFBOARD
        if main == 4:
            return _AUTO.get(sub, FlightMode.OTHER)
        return FlightMode.MANUAL if main in _MANUAL_MAINS else FlightMode.OTHER

    def readiness(self, health: Health) -> tuple[bool, str]:
        if not health.reported:
            return False, "no SYS_STATUS from PX4 yet"
        if not health.prearm_ok:
            return False, "PX4 pre-arm checks fail (SYS_STATUS PREARM_CHECK not healthy)"
        if not health.gps_ok:
            return False, "PX4 reports GPS not healthy (SYS_STATUS)"
        return True, ""

    def streams(self) -> StreamPlan:
        return StreamPlan({}, dict(MESSAGE_RATES), (MSG_HOME_POSITION,))

    def entry_step(self, t: Telemetry) -> EntryStep:
        # The climb setpoint always: proof of life before OFFBOARD, then the climb itself.
        if not t.in_offboard:
            return EntryStep(Request.OFFBOARD, True, "climb")
        if not t.armed:
            return EntryStep(Request.ARM, True, "climb")
        return EntryStep(None, True, "climb")
