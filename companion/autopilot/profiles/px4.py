"""PX4: custom_mode is (main << 16) | (sub << 24); readiness is its PREARM_CHECK bit."""

from __future__ import annotations

import math

from companion.autopilot.interface import EntryStep, FlightMode, Request, Telemetry
from companion.autopilot.profiles.base import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MESSAGE_RATES,
    MSG_HOME_POSITION,
    PARAM_INT32,
    PARAM_REAL32,
    AutopilotProfile,
    CompanionLoss,
    Health,
    MavCommand,
    StreamPlan,
    bytewise_int,
    int_of_bytewise,
    is_integer_type,
    standard_command,
)

MAV_AUTOPILOT_PX4 = 12
OFFBOARD = (6, 0)  # main, sub
HOLD = (4, 3)  # AUTO.LOITER
_AUTO = {2: FlightMode.TAKEOFF, 3: FlightMode.HOLD, 5: FlightMode.RETURN, 6: FlightMode.LAND}
_MANUAL_MAINS = {1, 2, 3, 5, 7, 8}  # MANUAL, ALTCTL, POSCTL, ACRO, STABILIZED, RATTITUDE
# Offboard loss (commander_params.c): after COM_OF_LOSS_T s without a setpoint, leave
# OFFBOARD for COM_OBL_RC_ACT: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold.
OFFBOARD_LOSS_TIMEOUT = 1.0  # s: PX4's default, set anyway (old releases had 0)
OBL_LAND, OBL_HOLD = 4, 5
_PARAM_TYPES = {"COM_OF_LOSS_T": PARAM_REAL32, "COM_OBL_RC_ACT": PARAM_INT32}


def custom_mode(main: int, sub: int) -> int:
    return (main << 16) | (sub << 24)


class Px4Profile(AutopilotProfile):
    """PX4 (HEARTBEAT.autopilot 12): OFFBOARD needs setpoints flowing before the switch."""

    name = "px4"
    mav_autopilot = MAV_AUTOPILOT_PX4

    def command_for(self, what: Request, value: float = math.nan) -> MavCommand | None:
        return standard_command(what, value, OFFBOARD, HOLD)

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

    def companion_loss_params(
        self, policy: CompanionLoss, companion_sysid: int
    ) -> dict[str, float]:
        action = OBL_LAND if policy == "land" else OBL_HOLD
        return {"COM_OF_LOSS_T": OFFBOARD_LOSS_TIMEOUT, "COM_OBL_RC_ACT": float(action)}

    def param_type(self, name: str) -> int:
        return _PARAM_TYPES.get(name, PARAM_REAL32)

    def encode_param(self, name: str, value: float) -> tuple[float, int]:
        kind = self.param_type(name)  # PX4 carries integers bytewise
        return (bytewise_int(value) if is_integer_type(kind) else float(value)), kind

    def decode_param(self, carried: float, mav_type: int) -> float:
        return int_of_bytewise(carried) if is_integer_type(mav_type) else float(carried)

    def entry_step(self, t: Telemetry) -> EntryStep:
        # The climb setpoint always: proof of life before OFFBOARD, then the climb itself.
        if not t.in_offboard:
            return EntryStep(Request.OFFBOARD, True, "climb")
        if not t.armed:
            return EntryStep(Request.ARM, True, "climb")
        return EntryStep(None, True, "climb")
