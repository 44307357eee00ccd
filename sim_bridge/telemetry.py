"""Telemetry streams: which messages go out on a link, how often, and how they are built.

Default rates are the personas' own (``Persona.api_stream_hz`` and friends). Rates above
the physics rate are capped to it (one message per physics step at most). The builders
read the flight (:class:`sim_bridge.flight.Flight`) and encode with the autopilot's
MAVLink encoder.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sim_bridge.flight import Flight
from sim_bridge.mavlink import PROTOCOL_VERSION_ID, Encoder, Message, ProtocolVersion, mav
from sim_bridge.modes import FlightMode
from sim_bridge.personas.base import version_word

Builder = Callable[[Flight, Encoder], Message]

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
VFR_HUD = mav.MAVLINK_MSG_ID_VFR_HUD
PROTOCOL_VERSION = PROTOCOL_VERSION_ID

# ArduPilot's REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) → the messages we simulate.
DATA_STREAMS = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (SYS_STATUS, GPS_RAW_INT),
    mav.MAV_DATA_STREAM_POSITION: (GLOBAL_POSITION_INT, LOCAL_POSITION_NED),
    mav.MAV_DATA_STREAM_EXTRA1: (ATTITUDE,),
    mav.MAV_DATA_STREAM_EXTRA2: (VFR_HUD,),
    mav.MAV_DATA_STREAM_EXTRA3: (BATTERY_STATUS, EXTENDED_SYS_STATE, EKF_STATUS_REPORT),
}


class Streams:
    """Per-link schedule: message id → interval (s), and when each is next due."""

    def __init__(self, defaults_hz: dict[int, float], max_hz: float, phase: float = 0.0) -> None:
        """``phase`` in [0, 1): a stream starts that fraction of its interval late, so that
        a fleet's vehicles do not all send their slower streams in the same step."""
        self.defaults = {k: 1.0 / v for k, v in defaults_hz.items()}
        self.max_hz = max_hz
        self.phase = phase % 1.0
        self.interval: dict[int, float] = dict(self.defaults)
        self.next_due: dict[int, float] = {}
        self._earliest = -math.inf  # no stream due before this (−inf: not known)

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
        self._earliest = -math.inf
        return mav.MAV_RESULT_ACCEPTED

    def set_rate(self, msg_id: int, hz: float) -> None:
        """Stream at ``hz`` (0 stops it)."""
        if hz <= 0:
            self.interval.pop(msg_id, None)
        else:
            self.interval[msg_id] = max(1.0 / hz, 1.0 / self.max_hz)
        self.next_due.pop(msg_id, None)
        self._earliest = -math.inf

    def due(self, now: float) -> list[int]:
        """Message ids due at ``now``; schedules their next time."""
        cut = now + 1e-9
        if cut < self._earliest:
            return []  # what the loop below would find, without it
        out = []
        next_due, phase, earliest = self.next_due, self.phase, math.inf
        for msg_id, interval in self.interval.items():
            t = next_due.get(msg_id)
            if t is None:  # first seen: due now, or its phase of an interval later
                next_due[msg_id] = t = now + phase * interval
            if cut >= t:
                out.append(msg_id)
                # Keep the phase (no drift), but never queue up missed sends.
                next_due[msg_id] = t = (now if now - t > interval else t) + interval
            if t < earliest:
                earliest = t
        self._earliest = earliest  # every stream is scheduled now: none is due before this
        return out


def _time_boot_ms(f: Flight) -> int:
    return max(0, int((f.now - f.boot_time) * 1000)) & 0xFFFFFFFF


def _battery_mv(f: Flight) -> int:
    return round(1000 * (14.0 + 2.8 * f.state.battery))


def _landed_state(f: Flight) -> int:
    if f.state.on_ground:
        return mav.MAV_LANDED_STATE_ON_GROUND
    if f.mode == FlightMode.LAND or (f.mode == FlightMode.RTL and f.rtl_phase == 2):
        return mav.MAV_LANDED_STATE_LANDING
    if f.mode == FlightMode.TAKEOFF:
        return mav.MAV_LANDED_STATE_TAKEOFF
    return mav.MAV_LANDED_STATE_IN_AIR


def _heartbeat(f: Flight, enc: Encoder) -> Message:
    p = f.persona
    return enc.heartbeat_encode(
        mav.MAV_TYPE_QUADROTOR, p.autopilot, p.base_mode(f.mode, f.armed),
        p.custom_mode(f.mode), p.system_status(f.ready, f.armed, f.in_air, f.failsafe), 3,
    )  # fmt: skip


_SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_SENSOR_BATTERY
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)  # fmt: skip


def _sys_status(f: Flight, enc: Encoder) -> Message:
    health = _SENSORS
    if not f.gps_ok:
        health &= ~mav.MAV_SYS_STATUS_SENSOR_GPS
    if not f.motors_ok:
        health &= ~mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    if f.battery_low:
        health &= ~mav.MAV_SYS_STATUS_SENSOR_BATTERY
    if not f.ready:
        health &= ~mav.MAV_SYS_STATUS_AHRS  # the estimator is still settling
    if not (f.armed or f.can_arm()):  # both autopilots pass their checks once armed
        health &= ~mav.MAV_SYS_STATUS_PREARM_CHECK
    pct = round(f.state.battery * 100)
    return enc.sys_status_encode(
        _SENSORS, _SENSORS, health, 200, _battery_mv(f), 1000 if f.in_air else 50, pct,
        0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def _pos_vel(f: Flight) -> tuple[list[float], list[float]]:
    """The step's reported position and velocity as Python floats: numpy scalars cost
    several times more in the builders' arithmetic and in pymavlink's ``struct`` packing
    (the values, and so the bytes, are the same); converted once a step."""
    return f.reported_floats()


def _global_position(f: Flight, enc: Encoder) -> Message:
    pos, vel = f.reported_floats()  # as _pos_vel
    lat, lon, alt = f.geodetic_lla()
    hdg = round(math.degrees(f.state.yaw) * 100) % 36000
    return enc.global_position_int_encode(
        _time_boot_ms(f), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
        round(-pos[2] * 1000), round(vel[0] * 100), round(vel[1] * 100), round(vel[2] * 100), hdg,
    )  # fmt: skip


def _local_position(f: Flight, enc: Encoder) -> Message:
    pos, vel = f.reported_floats()  # as _pos_vel
    return enc.local_position_ned_encode(
        _time_boot_ms(f), pos[0], pos[1], pos[2], vel[0], vel[1], vel[2]
    )


def _attitude(f: Flight, enc: Encoder) -> Message:
    s = f.state
    p, q, r = f.body_rates
    return enc.attitude_encode(_time_boot_ms(f), s.roll, s.pitch, s.yaw, p, q, r)


def _vfr_hud(f: Flight, enc: Encoder) -> Message:
    vel = f.reported_floats()[1]  # Python floats, as in _pos_vel
    speed = math.hypot(vel[0], vel[1])
    heading = round(math.degrees(f.state.yaw)) % 360
    # Hover near half throttle, more climbing; nothing disarmed or on the ground.
    throttle = 0 if not (f.armed and f.in_air) else min(100, max(0, round(50 - 10 * vel[2])))
    return enc.vfr_hud_encode(
        speed, speed, heading, throttle, f.geodetic_lla()[2], -float(vel[2])
    )  # no wind: airspeed is the ground speed


def _extended_sys_state(f: Flight, enc: Encoder) -> Message:
    return enc.extended_sys_state_encode(mav.MAV_VTOL_STATE_UNDEFINED, _landed_state(f))


def _gps_raw(f: Flight, enc: Encoder) -> Message:
    vel = f.reported_floats()[1]  # Python floats, as in _pos_vel
    lat, lon, alt = f.geodetic_lla()
    fix = mav.GPS_FIX_TYPE_3D_FIX if f.gps_ok else mav.GPS_FIX_TYPE_NO_FIX
    cog = round(math.degrees(math.atan2(vel[1], vel[0])) * 100) % 36000
    # HDOP/VDOP × 100 and accuracies (mm, mm/s) of a good GNSS fix; unknown without one.
    eph, epv, h_acc, v_acc, vel_acc = (
        (70, 110, 450, 750, 180) if f.gps_ok else (65535, 65535, 0, 0, 0)
    )
    return enc.gps_raw_int_encode(
        _time_boot_ms(f) * 1000, fix, round(lat * 1e7), round(lon * 1e7),
        round(alt * 1000), eph, epv, round(math.hypot(vel[0], vel[1]) * 100), cog,
        12 if f.gps_ok else 0, 0, h_acc, v_acc, vel_acc, 0, 0,
    )  # fmt: skip


def _battery(f: Flight, enc: Encoder) -> Message:
    cells = [_battery_mv(f) // 4] * 4 + [65535] * 6
    return enc.battery_status_encode(
        0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 2500, cells,
        1000 if f.in_air else 50, -1, -1, round(f.state.battery * 100),
    )  # fmt: skip


_EKF_GOOD = (
    mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT | mav.EKF_POS_HORIZ_REL
    | mav.EKF_POS_HORIZ_ABS | mav.EKF_POS_VERT_ABS | mav.EKF_PRED_POS_HORIZ_REL
    | mav.EKF_PRED_POS_HORIZ_ABS
)  # fmt: skip


def _ekf_status(f: Flight, enc: Encoder) -> Message:
    """ArduPilot's estimator report (MAVSDK reads it for health on ArduPilot)."""
    if f.gps_ok and f.ready:
        flags = _EKF_GOOD
    elif f.gps_ok:  # settling: a predicted absolute position, not yet a solution
        flags = _EKF_GOOD & ~mav.EKF_POS_HORIZ_ABS
    else:
        flags = mav.EKF_ATTITUDE | mav.EKF_VELOCITY_VERT | mav.EKF_CONST_POS_MODE
    return enc.ekf_status_report_encode(flags, 0.02, 0.02, 0.02, 0.01, 0.0, 0.0)


def _home(f: Flight, enc: Encoder) -> Message:
    h = f.home
    return enc.home_position_encode(
        round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000), 0.0, 0.0, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
    )  # fmt: skip


def _autopilot_version(f: Flight, enc: Encoder) -> Message:
    uid = 0x5157_0000_0000 + f.sysid
    fw = f.persona.firmware
    return enc.autopilot_version_encode(
        f.persona.capabilities(), version_word(fw.flight), version_word(fw.middleware), 0, 0,
        list(fw.git_hash), [0] * 8, [0] * 8, fw.vendor_id, fw.product_id, uid,
    )  # fmt: skip


def _protocol_version(f: Flight, enc: Encoder) -> Message:
    """Speaking MAVLink 2, understanding 1 and 2 (as PX4 and ArduPilot answer); hashes
    unknown (zero)."""
    return ProtocolVersion(200, 100, 200, b"", b"")


BUILDERS: dict[int, Builder] = {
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
    VFR_HUD: _vfr_hud,
    PROTOCOL_VERSION: _protocol_version,
}
