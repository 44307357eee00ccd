"""ArduCopter: custom_mode is the mode number; it takes off itself, in GUIDED; readiness is
its PREARM_CHECK bit after a 3D fix."""

from __future__ import annotations

import math

from companion.autopilot.interface import EntryStep, FlightMode, LandedState, Request, Telemetry
from companion.autopilot.profiles.base import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MESSAGE_RATES,
    MSG_HOME_POSITION,
    PARAM_INT8,
    PARAM_INT16,
    PARAM_REAL32,
    AutopilotProfile,
    CompanionLoss,
    Health,
    MavCommand,
    StreamPlan,
    standard_command,
)

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
GUIDED = 4
BRAKE = 17
_MODES = {
    GUIDED: FlightMode.OFFBOARD,
    BRAKE: FlightMode.HOLD,
    5: FlightMode.HOLD,  # LOITER
    9: FlightMode.LAND,
    6: FlightMode.RETURN,  # RTL
    21: FlightMode.RETURN,  # SMART_RTL
    27: FlightMode.RETURN,  # AUTO_RTL
    0: FlightMode.MANUAL,  # STABILIZE
    1: FlightMode.MANUAL,  # ACRO
    2: FlightMode.MANUAL,  # ALT_HOLD
    16: FlightMode.MANUAL,  # POSHOLD
}
# A velocity target older than GUID_TIMEOUT s is zeroed: the vehicle stops and hovers, in
# GUIDED, for ever. Landing takes the GCS failsafe, fed by our heartbeat: SYSID_MYGCS is
# the companion's system id, FS_GCS_ENABLE 5 lands after FS_GCS_TIMEOUT s without it.
GUIDED_TIMEOUT = 1.0  # s (ArduCopter's range 0.1–5, default 3)
GCS_TIMEOUT = 3.0  # s (range 2–120): three of our 1 Hz heartbeats
FS_GCS_LAND = 5
_PARAM_TYPES = {
    "GUID_TIMEOUT": PARAM_REAL32, "SYSID_MYGCS": PARAM_INT16, "FS_GCS_TIMEOUT": PARAM_REAL32,
    "FS_GCS_ENABLE": PARAM_INT8,
}  # fmt: skip
# MAV_DATA_STREAM groups it needs (it streams little unasked), before the exact rates.
_DATA_STREAMS = {6: 20.0, 2: 2.0, 12: 5.0}  # POSITION, EXTENDED_STATUS, EXTRA3


class ArduPilotProfile(AutopilotProfile):
    """ArduCopter (HEARTBEAT.autopilot 3): GUIDED, arm, then its own NAV_TAKEOFF."""

    name = "ardupilot"
    mav_autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA

    def command_for(self, what: Request, value: float = math.nan) -> MavCommand | None:
        return standard_command(what, value, (GUIDED, 0), (BRAKE, 0))

    def flight_mode(self, base_mode: int, custom_mode: int) -> FlightMode:
        if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return FlightMode.UNKNOWN
        return _MODES.get(custom_mode, FlightMode.OTHER)

    def readiness(self, health: Health) -> tuple[bool, str]:
        # Its own pre-arm state: the GPS has its fix well before the EKF's position
        # estimate is ready, and arming is refused until then ("Need Position Estimate").
        if not health.reported:
            return False, "no SYS_STATUS from ArduPilot yet"
        if health.gps_fix < 3:
            return False, f"ArduPilot has no 3D GPS fix (GPS_RAW_INT fix_type {health.gps_fix})"
        if not health.gps_ok:
            return False, "ArduPilot reports GPS not healthy (SYS_STATUS)"
        if not health.prearm_ok:
            return False, "ArduPilot pre-arm checks fail (SYS_STATUS PREARM_CHECK not healthy)"
        return True, ""

    def streams(self) -> StreamPlan:
        return StreamPlan(dict(_DATA_STREAMS), dict(MESSAGE_RATES), (MSG_HOME_POSITION,))

    def companion_loss_params(
        self, policy: CompanionLoss, companion_sysid: int
    ) -> dict[str, float]:
        if policy == "hold":
            return {"GUID_TIMEOUT": GUIDED_TIMEOUT}
        # FS_GCS_ENABLE last: never armed with a GCS failsafe watching somebody else.
        return {
            "GUID_TIMEOUT": GUIDED_TIMEOUT, "SYSID_MYGCS": float(companion_sysid),
            "FS_GCS_TIMEOUT": GCS_TIMEOUT, "FS_GCS_ENABLE": float(FS_GCS_LAND),
        }  # fmt: skip

    def param_type(self, name: str) -> int:
        return _PARAM_TYPES.get(name, PARAM_REAL32)

    def entry_step(self, t: Telemetry) -> EntryStep:
        # No setpoints on the ground: ArduPilot's own take-off climbs.
        if not t.in_offboard:
            return EntryStep(Request.OFFBOARD, False, "takeoff")
        if not t.armed:
            return EntryStep(Request.ARM, False, "takeoff")
        if t.landed is LandedState.ON_GROUND:
            return EntryStep(Request.TAKEOFF, False, "takeoff")
        return EntryStep(None, False, "takeoff")
