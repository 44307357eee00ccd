"""PX4 persona (facts: ../shared/reference/mavlink.md §1.3, §2)."""

from __future__ import annotations

import struct
from typing import ClassVar

from sim_bridge.mavlink import Message, mav
from sim_bridge.modes import FlightMode
from sim_bridge.personas.base import (
    ACC_BITS,
    FORCE_SET,
    POS_BITS,
    VEL_BITS,
    Firmware,
    Param,
    Persona,
    Setpoint,
    finite,
    velocity_of,
    yaw_of,
)
from sim_bridge.realism import RealismNumbers

# (main, sub) of PX4's custom mode, from px4_custom_mode.h.
_MODES: dict[FlightMode, tuple[int, int]] = {
    FlightMode.MANUAL: (1, 0),
    FlightMode.ALTITUDE: (2, 0),
    FlightMode.POSITION: (3, 0),
    FlightMode.TAKEOFF: (4, 2),
    FlightMode.HOLD: (4, 3),
    FlightMode.MISSION: (4, 4),
    FlightMode.RTL: (4, 5),
    FlightMode.LAND: (4, 6),
    FlightMode.OFFBOARD: (6, 0),
    FlightMode.STABILIZED: (7, 0),
}
_AUTO = {FlightMode.TAKEOFF, FlightMode.HOLD, FlightMode.MISSION, FlightMode.RTL, FlightMode.LAND}
# COM_OBL_RC_ACT: the mode the offboard-loss failsafe switches to (no RC: Manual holds).
_OFFBOARD_LOSS_ACTION = {
    0: FlightMode.POSITION, 1: FlightMode.ALTITUDE, 2: FlightMode.HOLD, 3: FlightMode.RTL,
    4: FlightMode.LAND, 5: FlightMode.HOLD,
}  # fmt: skip

INT = mav.MAV_PARAM_TYPE_INT32

# Commander's mode names (mode_util::nav_state_names) and health-check wordings.
_NAMES = {
    FlightMode.MANUAL: "Manual", FlightMode.ALTITUDE: "Altitude",
    FlightMode.POSITION: "Position", FlightMode.TAKEOFF: "Takeoff", FlightMode.HOLD: "Hold",
    FlightMode.MISSION: "Mission", FlightMode.RTL: "Return", FlightMode.LAND: "Land",
    FlightMode.OFFBOARD: "Offboard", FlightMode.STABILIZED: "Stabilized",
    FlightMode.BRAKE: "Hold",
}  # fmt: skip
# "gps": the estimator's GPS check (estimatorCheck.cpp); "position": a GPS fix but no global
# position estimate yet (EKF2_REQ_GPS_H), reported as an event; the STATUSTEXT is
# Commander's refusal.
_PREARM = {
    "gps": "Preflight Fail: GPS fix too low",
    "position": "Arming denied: Resolve system health failures first",
    "motors": "Preflight Fail: ESC failure",
    "battery": "Preflight Fail: low battery",
    "failsafe": "Preflight Fail: failsafe active",
}

# Default stream rates, Hz, from mavlink_main.cpp: the "onboard" mode of the API link
# and the "normal" mode of the GCS link (a TCP client gets the GCS rates).
_ATTITUDE = mav.MAVLINK_MSG_ID_ATTITUDE
_GLOBAL = mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_LOCAL = mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_SYS = mav.MAVLINK_MSG_ID_SYS_STATUS
_EXT = mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
_GPS = mav.MAVLINK_MSG_ID_GPS_RAW_INT
_BATTERY = mav.MAVLINK_MSG_ID_BATTERY_STATUS
_HOME = mav.MAVLINK_MSG_ID_HOME_POSITION
_HUD = mav.MAVLINK_MSG_ID_VFR_HUD
ONBOARD_HZ = {
    _ATTITUDE: 100.0, _GLOBAL: 50.0, _LOCAL: 30.0, _SYS: 5.0, _EXT: 5.0, _GPS: 5.0,
    _BATTERY: 0.5, _HOME: 0.5, _HUD: 10.0,
}  # fmt: skip
NORMAL_HZ = {
    _ATTITUDE: 15.0, _GLOBAL: 5.0, _LOCAL: 1.0, _SYS: 1.0, _EXT: 1.0, _GPS: 1.0,
    _BATTERY: 0.5, _HOME: 0.5, _HUD: 4.0,
}  # fmt: skip


class PX4(Persona):
    name = "px4"
    autopilot = mav.MAV_AUTOPILOT_PX4
    arm_refused = mav.MAV_RESULT_TEMPORARILY_REJECTED  # Commander: TRANSITION_DENIED
    mode_refused = mav.MAV_RESULT_TEMPORARILY_REJECTED
    boot_mode = FlightMode.HOLD
    gps_share = 0.5  # EKF2 fuses GPS only after EKF2_REQ_GPS_H s of good fixes
    modes_need_estimate = True  # a mode's can_run needs the global position estimate
    ready_after = 5.0  # PX4 SITL
    api_stream_hz: ClassVar[dict[int, float]] = ONBOARD_HZ
    gcs_stream_hz: ClassVar[dict[int, float]] = NORMAL_HZ
    serial_stream_hz: ClassVar[dict[int, float]] = NORMAL_HZ
    guided_takeoff = False  # NAV_TAKEOFF is the TAKEOFF mode; it ends in HOLD
    offboard_entry_holds = False
    disarms_on_touchdown = False  # COM_DISARM_LAND after landing instead
    reposition_mode = FlightMode.HOLD  # Navigator: applied armed, in Hold or switching to it
    reposition_strict = False
    sysid_params: ClassVar[tuple[str, ...]] = ("MAV_SYS_ID",)
    # Measured on PX4 SIH (v1.15): 2.1–2.6 m sideways by the end of a take-off; the tracking
    # error is what made formed tests stall there (0.1–0.3 m/s).
    realism: ClassVar[RealismNumbers] = RealismNumbers(2.3, 5.0, 0.2, 1.0)
    # PX4 v1.15.4 (the current 1.15 release); SITL reports no board ids.
    param_file = True  # @PARAM/param.pck over FTP, as PX4 main serves it (PX4-Autopilot#28435)
    firmware: ClassVar[Firmware] = Firmware((1, 15, 4), (1, 15, 4), b"\0" * 8, 0, 0)
    ignored_messages: ClassVar[frozenset[str]] = frozenset({"REQUEST_DATA_STREAM"})
    params: ClassVar[dict[str, Param]] = {
        "MIS_TAKEOFF_ALT": Param(2.5),
        "COM_OF_LOSS_T": Param(1.0),
        "COM_OBL_RC_ACT": Param(
            0, INT
        ),  # 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold
        "COM_DISARM_LAND": Param(2.0),
        "COM_DISARM_PRFLT": Param(10.0),
        "RTL_RETURN_ALT": Param(30.0),
        "MPC_XY_VEL_MAX": Param(12.0),
        "MPC_Z_VEL_MAX_UP": Param(3.0),
        "MPC_Z_VEL_MAX_DN": Param(1.5),
        "MPC_LAND_SPEED": Param(0.7),
        "MAV_SYS_ID": Param(1, INT),
    }
    # What QGC's PX4 plugin, MAVSDK and MAVProxy look at on connecting (PX4 SITL values).
    listed_params: ClassVar[dict[str, Param]] = {
        "SYS_AUTOSTART": Param(4001, INT),  # gz_x500
        "SYS_AUTOCONFIG": Param(0, INT),
        "SYS_HITL": Param(0, INT),
        "MAV_TYPE": Param(2, INT),
        "MAV_COMP_ID": Param(1, INT),
        "CAL_ACC0_ID": Param(1310988, INT),
        "CAL_GYRO0_ID": Param(1310988, INT),
        "CAL_MAG0_ID": Param(197388, INT),
        "CAL_MAG0_ROT": Param(0, INT),
        "SENS_BOARD_ROT": Param(0, INT),
        "COM_RC_IN_MODE": Param(1, INT),
        "COM_ARM_WO_GPS": Param(1, INT),
        "COM_FLTMODE1": Param(-1, INT),
        "RC_MAP_FLTMODE": Param(0, INT),
        "NAV_DLL_ACT": Param(0, INT),
        "NAV_RCL_ACT": Param(2, INT),
        "NAV_ACC_RAD": Param(2.0),
        "MPC_XY_CRUISE": Param(5.0),
        "MPC_TKO_SPEED": Param(1.5),
        "MIS_DIST_1WP": Param(900.0),
        "GF_ACTION": Param(2, INT),
        "GF_MAX_HOR_DIST": Param(0.0),
        "GF_MAX_VER_DIST": Param(0.0),
        "BAT1_N_CELLS": Param(4, INT),
        "BAT1_V_CHARGED": Param(4.05),
        "BAT1_V_EMPTY": Param(3.6),
        "BAT_LOW_THR": Param(0.15),
        "BAT_CRIT_THR": Param(0.07),
    }

    def prearm_text(self, reason: str) -> str:
        return _PREARM[reason]

    def mode_refused_text(self, mode: FlightMode) -> str:
        return f"Switching to {_NAMES[mode]} is currently not available"  # Commander

    def accepts_setpoint(self, mode: FlightMode) -> bool:
        return True  # proof of life in any mode; flown only in OFFBOARD

    def takeoff_altitude(self, p7: float, home_alt: float, params: dict[str, float]) -> float:
        if finite(p7) and p7 - home_alt > 0.5:
            return p7 - home_alt  # param 7 is an AMSL altitude
        return params["MIS_TAKEOFF_ALT"]

    def default_takeoff_altitude(self, params: dict[str, float]) -> float:
        return params["MIS_TAKEOFF_ALT"]

    def land_speed(self, params: dict[str, float]) -> float:
        return params["MPC_LAND_SPEED"]

    def rtl_altitude(self, params: dict[str, float]) -> float:
        return params["RTL_RETURN_ALT"]

    def offboard_loss_timeout(self, params: dict[str, float]) -> float:
        return params["COM_OF_LOSS_T"]

    def offboard_loss_mode(self, params: dict[str, float]) -> FlightMode:
        return _OFFBOARD_LOSS_ACTION.get(int(params["COM_OBL_RC_ACT"]), FlightMode.HOLD)

    def velocity_timeout(self, params: dict[str, float]) -> None:
        return None

    def disarm_delay(self, params: dict[str, float], after_flight: bool) -> float:
        return params["COM_DISARM_LAND"] if after_flight else params["COM_DISARM_PRFLT"]

    def custom_mode(self, mode: FlightMode) -> int:
        main, sub = _MODES[mode]
        return (main << 16) | (sub << 24)

    def mode_from_command(self, p1: float, p2: float, p3: float) -> FlightMode | None:
        if not finite(p1, p2) or not (int(p1) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return None
        sub = int(p3) if finite(p3) else 0
        main = int(p2)
        for mode, (m, s) in _MODES.items():
            if m == main and (s == sub or (main != 4 and s == 0)):
                return mode
        return None

    def base_mode(self, mode: FlightMode, armed: bool) -> int:
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if mode in _AUTO:
            flags |= mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        elif mode in (FlightMode.OFFBOARD, FlightMode.POSITION):
            flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if mode in (
            FlightMode.MANUAL,
            FlightMode.STABILIZED,
            FlightMode.ALTITUDE,
            FlightMode.POSITION,
        ):
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        return flags | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)

    def system_status(self, ready: bool, armed: bool, in_air: bool, failsafe: bool) -> int:
        if failsafe:
            return mav.MAV_STATE_CRITICAL
        if not ready:
            return mav.MAV_STATE_BOOT
        return mav.MAV_STATE_ACTIVE if armed else mav.MAV_STATE_STANDBY

    def decode_setpoint(self, msg: Message, yaw_now: float) -> Setpoint | None:
        # Only LOCAL_NED and BODY_NED; ignored axes; a group is active if not ignored.
        mask = int(msg.type_mask)
        frame = int(msg.coordinate_frame)
        if frame not in (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_NED):
            return None
        if mask & FORCE_SET:
            return None
        use_pos = (mask & POS_BITS) != POS_BITS
        use_vel = (mask & VEL_BITS) != VEL_BITS
        use_acc = (mask & ACC_BITS) != ACC_BITS
        if not (use_pos or use_vel or use_acc):
            return None
        if use_acc and not finite(msg.afx, msg.afy, msg.afz):
            return None  # NaN in a used field is rejected (the acceleration is not flown)
        pos = vel = None
        if use_pos:
            if frame == mav.MAV_FRAME_BODY_NED or not finite(msg.x, msg.y, msg.z):
                return None  # PX4 drops BODY_NED positions; NaN in a used field is rejected
            pos = (float(msg.x), float(msg.y), float(msg.z))
        if use_vel:
            # BODY_NED velocity is rotated by yaw only (PX4 main).
            vel = velocity_of(msg, 100.0, yaw_now if frame == mav.MAV_FRAME_BODY_NED else None)
            if vel is None:
                return None
        yaw, rate = yaw_of(msg, mask)
        return Setpoint(pos, vel, yaw, rate, frame)

    def message_interval(self, known: bool, interval_s: float | None) -> tuple[int, int]:
        # MavlinkReceiver::get_message_interval: the stream's interval in µs, 0 without one
        # (any id); the command is then acknowledged ACCEPTED.
        us = 0 if interval_s is None else round(interval_s * 1e6)
        return us, mav.MAV_RESULT_ACCEPTED

    def capabilities(self) -> int:
        return (
            mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
            | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        )  # fmt: skip

    def encode_param(self, value: float, kind: int) -> float:
        if kind == INT:  # PX4 sends integer parameters bytewise inside the float field
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return float(value)

    def decode_param(self, carried: float, kind: int) -> float:
        if kind == INT:
            return float(struct.unpack("<i", struct.pack("<f", carried))[0])
        return float(carried)
