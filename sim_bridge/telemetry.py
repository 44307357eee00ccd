"""Telemetry streams: which messages go out on a link, how often, and how they are built.

Default rates are the personas' own: PX4's "onboard" link (the API port) and "normal" link
(the GCS port) from ``mavlink_main.cpp``; ArduCopter streams nothing until a client asks
with REQUEST_DATA_STREAM or SET_MESSAGE_INTERVAL. Rates above the physics rate are capped
to it (one message per physics step at most).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from sim_bridge.mavlink import Message, mav

if TYPE_CHECKING:
    from sim_bridge.autopilot import Autopilot


HEARTBEAT = mav.MAVLINK_MSG_ID_HEARTBEAT
SYS_STATUS = mav.MAVLINK_MSG_ID_SYS_STATUS
GPS_RAW_INT = mav.MAVLINK_MSG_ID_GPS_RAW_INT
ATTITUDE = mav.MAVLINK_MSG_ID_ATTITUDE
LOCAL_POSITION_NED = mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
GLOBAL_POSITION_INT = mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
BATTERY_STATUS = mav.MAVLINK_MSG_ID_BATTERY_STATUS
AUTOPILOT_VERSION = mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
HOME_POSITION = mav.MAVLINK_MSG_ID_HOME_POSITION
EXTENDED_SYS_STATE = mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
EKF_STATUS_REPORT = mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT

PX4_ONBOARD_HZ = {
    ATTITUDE: 100.0, GLOBAL_POSITION_INT: 50.0, LOCAL_POSITION_NED: 30.0, SYS_STATUS: 5.0,
    EXTENDED_SYS_STATE: 5.0, GPS_RAW_INT: 5.0, BATTERY_STATUS: 0.5, HOME_POSITION: 0.5,
}  # fmt: skip
PX4_NORMAL_HZ = {
    ATTITUDE: 15.0, GLOBAL_POSITION_INT: 5.0, LOCAL_POSITION_NED: 1.0, SYS_STATUS: 1.0,
    EXTENDED_SYS_STATE: 1.0, GPS_RAW_INT: 1.0, BATTERY_STATUS: 0.5, HOME_POSITION: 0.5,
}  # fmt: skip

# ArduPilot's REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) → the messages we simulate.
DATA_STREAMS = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (SYS_STATUS, GPS_RAW_INT),
    mav.MAV_DATA_STREAM_POSITION: (GLOBAL_POSITION_INT, LOCAL_POSITION_NED),
    mav.MAV_DATA_STREAM_EXTRA1: (ATTITUDE,),
    mav.MAV_DATA_STREAM_EXTRA3: (BATTERY_STATUS, EXTENDED_SYS_STATE, EKF_STATUS_REPORT),
}


class Streams:
    """Per-link schedule: message id → interval (s), and when each is next due."""

    def __init__(self, defaults_hz: dict[int, float], max_hz: float) -> None:
        self.defaults = {k: 1.0 / v for k, v in defaults_hz.items()}
        self.max_hz = max_hz
        self.interval: dict[int, float] = dict(self.defaults)
        self.next_due: dict[int, float] = {}

    def set_interval(self, msg_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: −1 off, 0 default, else µs."""
        if msg_id not in BUILDERS or not math.isfinite(interval_us):
            return mav.MAV_RESULT_DENIED if msg_id in BUILDERS else mav.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self.interval.pop(msg_id, None)
        elif interval_us == 0:
            if msg_id in self.defaults:
                self.interval[msg_id] = self.defaults[msg_id]
            else:
                self.interval.pop(msg_id, None)
        else:
            self.interval[msg_id] = max(interval_us / 1e6, 1.0 / self.max_hz)
        self.next_due.pop(msg_id, None)
        return mav.MAV_RESULT_ACCEPTED

    def set_rate(self, msg_id: int, hz: float) -> None:
        """Stream at ``hz`` (0 stops it)."""
        if hz <= 0:
            self.interval.pop(msg_id, None)
        else:
            self.interval[msg_id] = max(1.0 / hz, 1.0 / self.max_hz)
        self.next_due.pop(msg_id, None)

    def due(self, now: float) -> list[int]:
        """Message ids due at ``now``; schedules their next time."""
        out = []
        for msg_id, interval in self.interval.items():
            t = self.next_due.get(msg_id)
            if t is None or now + 1e-9 >= t:
                out.append(msg_id)
                # Keep the phase (no drift), but never queue up missed sends.
                base = now if t is None or now - t > interval else t
                self.next_due[msg_id] = base + interval
        return out


def _heartbeat(ap: Autopilot) -> Message:
    p = ap.persona
    return ap.mav.heartbeat_encode(
        mav.MAV_TYPE_QUADROTOR, p.autopilot, p.base_mode(ap.mode, ap.armed),
        p.custom_mode(ap.mode), p.system_status(ap.ready, ap.armed, ap.in_air, ap.failsafe), 3,
    )  # fmt: skip


_SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_SENSOR_BATTERY
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)  # fmt: skip


def _sys_status(ap: Autopilot) -> Message:
    health = _SENSORS
    if not ap.gps_ok:
        health &= ~mav.MAV_SYS_STATUS_SENSOR_GPS
    if not ap.motors_ok:
        health &= ~mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    if ap.battery_low:
        health &= ~mav.MAV_SYS_STATUS_SENSOR_BATTERY
    if not ap.can_arm():
        health &= ~mav.MAV_SYS_STATUS_PREARM_CHECK
    pct = round(ap.state.battery * 100)
    return ap.mav.sys_status_encode(
        _SENSORS, _SENSORS, health, 200, ap.battery_voltage_mv(), 1000 if ap.in_air else 50, pct,
        0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def _global_position(ap: Autopilot) -> Message:
    pos, vel = ap.reported_pos(), ap.reported_vel()
    g = ap.geodetic()
    hdg = round(math.degrees(ap.state.yaw) * 100) % 36000
    return ap.mav.global_position_int_encode(
        ap.time_boot_ms(), round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), round(g.alt_m * 1000),
        round(-pos[2] * 1000), round(vel[0] * 100), round(vel[1] * 100), round(vel[2] * 100), hdg,
    )  # fmt: skip


def _local_position(ap: Autopilot) -> Message:
    pos, vel = ap.reported_pos(), ap.reported_vel()
    return ap.mav.local_position_ned_encode(
        ap.time_boot_ms(), pos[0], pos[1], pos[2], vel[0], vel[1], vel[2]
    )


def _attitude(ap: Autopilot) -> Message:
    s = ap.state
    return ap.mav.attitude_encode(ap.time_boot_ms(), s.roll, s.pitch, s.yaw, 0.0, 0.0, s.yaw_rate)


def _extended_sys_state(ap: Autopilot) -> Message:
    return ap.mav.extended_sys_state_encode(mav.MAV_VTOL_STATE_UNDEFINED, ap.landed_state())


def _gps_raw(ap: Autopilot) -> Message:
    vel = ap.reported_vel()
    g = ap.geodetic()
    fix = mav.GPS_FIX_TYPE_3D_FIX if ap.gps_ok else mav.GPS_FIX_TYPE_NO_FIX
    cog = round(math.degrees(math.atan2(vel[1], vel[0])) * 100) % 36000
    return ap.mav.gps_raw_int_encode(
        ap.time_boot_ms() * 1000, fix, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7),
        round(g.alt_m * 1000), 80, 120, round(math.hypot(vel[0], vel[1]) * 100), cog,
        12 if ap.gps_ok else 0,
    )  # fmt: skip


def _battery(ap: Autopilot) -> Message:
    cells = [ap.battery_voltage_mv() // 4] * 4 + [65535] * 6
    return ap.mav.battery_status_encode(
        0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 2500, cells,
        1000 if ap.in_air else 50, -1, -1, round(ap.state.battery * 100),
    )  # fmt: skip


_EKF_GOOD = (
    mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT | mav.EKF_POS_HORIZ_REL
    | mav.EKF_POS_HORIZ_ABS | mav.EKF_POS_VERT_ABS | mav.EKF_PRED_POS_HORIZ_REL
    | mav.EKF_PRED_POS_HORIZ_ABS
)  # fmt: skip


def _ekf_status(ap: Autopilot) -> Message:
    """ArduPilot's estimator report (MAVSDK reads it for health on ArduPilot)."""
    flags = (
        _EKF_GOOD
        if ap.gps_ok
        else (mav.EKF_ATTITUDE | mav.EKF_VELOCITY_VERT | mav.EKF_CONST_POS_MODE)
    )
    return ap.mav.ekf_status_report_encode(flags, 0.02, 0.02, 0.02, 0.01, 0.0, 0.0)


def _home(ap: Autopilot) -> Message:
    h = ap.home
    return ap.mav.home_position_encode(
        round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000), 0.0, 0.0, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
    )  # fmt: skip


def _autopilot_version(ap: Autopilot) -> Message:
    uid = 0x5157_0000_0000 + ap.sysid
    return ap.mav.autopilot_version_encode(
        ap.persona.capabilities(), 0x010F_00FF, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x0011,
        uid,
    )  # fmt: skip


BUILDERS: dict[int, Callable[[Autopilot], Message]] = {
    HEARTBEAT: _heartbeat,
    SYS_STATUS: _sys_status,
    GLOBAL_POSITION_INT: _global_position,
    LOCAL_POSITION_NED: _local_position,
    ATTITUDE: _attitude,
    EXTENDED_SYS_STATE: _extended_sys_state,
    GPS_RAW_INT: _gps_raw,
    BATTERY_STATUS: _battery,
    HOME_POSITION: _home,
    EKF_STATUS_REPORT: _ekf_status,
    AUTOPILOT_VERSION: _autopilot_version,
}
