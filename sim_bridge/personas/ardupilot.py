"""ArduCopter persona (facts: ../shared/reference/mavlink.md §1.3, §3)."""

from __future__ import annotations

import math
from typing import ClassVar

from sim_bridge.mavlink import Message, mav
from sim_bridge.modes import FlightMode
from sim_bridge.personas.base import (
    FORCE_SET,
    INTEGER_KINDS,
    POS_BITS,
    VEL_BITS,
    Firmware,
    Param,
    Persona,
    Setpoint,
    finite,
    rotate_yaw,
    velocity_of,
    yaw_of,
)
from sim_bridge.realism import RealismNumbers

# ArduCopter mode numbers (GCS_Copter::custom_mode()).
_MODES: dict[FlightMode, int] = {
    FlightMode.STABILIZED: 0,
    FlightMode.ALTITUDE: 2,
    FlightMode.MISSION: 3,
    FlightMode.OFFBOARD: 4,  # GUIDED
    FlightMode.HOLD: 5,  # LOITER
    FlightMode.RTL: 6,
    FlightMode.LAND: 9,
    FlightMode.POSITION: 16,  # POSHOLD
    FlightMode.BRAKE: 17,
}
_POSITION_CONTROLLED = {
    FlightMode.OFFBOARD, FlightMode.HOLD, FlightMode.RTL, FlightMode.LAND, FlightMode.POSITION,
    FlightMode.BRAKE, FlightMode.MISSION, FlightMode.TAKEOFF,
}  # fmt: skip
_BODY_FRAMES = (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED)
_OFFSET_FRAMES = (mav.MAV_FRAME_LOCAL_OFFSET_NED, *_BODY_FRAMES)

INT = mav.MAV_PARAM_TYPE_INT32
INT16 = mav.MAV_PARAM_TYPE_INT16
INT8 = mav.MAV_PARAM_TYPE_INT8

# FS_GCS_ENABLE → the mode its failsafe switches to: 5 Land, 7 Brake (or Land); the
# RTL and SmartRTL variants (1, 3, 4, 6) are all RTL here.
_GCS_FAILSAFE_MODE = {5: FlightMode.LAND, 7: FlightMode.BRAKE}

# Mode names as Copter's Mode::name() gives them.
_NAMES = {
    FlightMode.STABILIZED: "STABILIZE", FlightMode.ALTITUDE: "ALT_HOLD",
    FlightMode.MISSION: "AUTO", FlightMode.OFFBOARD: "GUIDED", FlightMode.HOLD: "LOITER",
    FlightMode.RTL: "RTL", FlightMode.LAND: "LAND", FlightMode.POSITION: "POSHOLD",
    FlightMode.BRAKE: "BRAKE", FlightMode.TAKEOFF: "GUIDED", FlightMode.MANUAL: "STABILIZE",
}  # fmt: skip
# check_failed() prefixes "PreArm: ". Without a fix, or with the EKF still settling after
# one, Copter's mandatory_gps_checks fail at copter.position_ok(): "Need Position Estimate".
_PREARM = {
    "gps": "PreArm: Need Position Estimate",
    "position": "PreArm: Need Position Estimate",
    "motors": "PreArm: Motors: Check frame class and type",
    "battery": "PreArm: Battery 1 below minimum arming voltage",
    "failsafe": "PreArm: Battery failsafe",
}


_INT_RANGE = {  # MAV_PARAM_TYPE → the values its integer type holds
    mav.MAV_PARAM_TYPE_INT8: (-(2**7), 2**7 - 1),
    mav.MAV_PARAM_TYPE_UINT8: (0, 2**8 - 1),
    mav.MAV_PARAM_TYPE_INT16: (-(2**15), 2**15 - 1),
    mav.MAV_PARAM_TYPE_UINT16: (0, 2**16 - 1),
    mav.MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
    mav.MAV_PARAM_TYPE_UINT32: (0, 2**32 - 1),
}


class ArduPilot(Persona):
    name = "ardupilot"
    autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    arm_refused = mav.MAV_RESULT_FAILED
    mode_refused = mav.MAV_RESULT_FAILED
    boot_mode = FlightMode.STABILIZED
    ready_after = 30.0  # a real ArduCopter SITL takes about 40 s
    gps_share = 0.4  # the GPS has its fix long before the EKF's position estimate is ready
    # Disarmed, position_ok() takes the EKF's predicted position: GUIDED is accepted with a
    # fix while arming is still refused (seen on ArduCopter 4.7-dev SITL).
    modes_need_estimate = False
    # Like a real ArduCopter on TCP/serial: nothing streams until a client asks.
    api_stream_hz: ClassVar[dict[int, float]] = {}
    gcs_stream_hz: ClassVar[dict[int, float]] = {}
    serial_stream_hz: ClassVar[dict[int, float]] = {}
    guided_takeoff = True  # a GUIDED takeoff: armed, landed, in GUIDED; ends in GUIDED
    offboard_entry_holds = True  # GUIDED starts by holding position
    disarms_on_touchdown = True  # in LAND
    reposition_mode = FlightMode.OFFBOARD  # GUIDED (handle_command_int_do_reposition)
    reposition_strict = True  # a point that needs sanitizing (0/0, unset) is DENIED
    sysid_params: ClassVar[tuple[str, ...]] = ("SYSID_THISMAV",)
    param_file = True  # AP_Filesystem_Param: @PARAM/param.pck, what MAVProxy fetches first
    # Not measured on ArduCopter SITL: PX4 SIH's numbers, assumed.
    realism: ClassVar[RealismNumbers] = RealismNumbers(2.3, 5.0, 0.2, 1.0)
    # ArduCopter V4.5.7 (the current 4.5 release); SITL reports no board ids.
    firmware: ClassVar[Firmware] = Firmware((4, 5, 7), None, b"\0" * 8, 0, 0)
    # GCS_MAVLINK::handle_message has no PING case: ArduPilot never answers one.
    ignored_messages: ClassVar[frozenset[str]] = frozenset({"PING"})
    # Types as ArduCopter declares them (AP_Int8/16/32, AP_Float).
    params: ClassVar[dict[str, Param]] = {
        "GUID_TIMEOUT": Param(3.0),
        "DISARM_DELAY": Param(10, INT8),
        "RTL_ALT": Param(1500, INT),  # centimetres
        "LAND_SPEED": Param(50, INT16),  # cm/s
        "WPNAV_SPEED": Param(1000.0),
        "PILOT_SPEED_UP": Param(250, INT16),
        "SYSID_THISMAV": Param(1, INT16),
        "FS_GCS_ENABLE": Param(0, INT8),  # 0 off, 1/2/3/4/6 RTL (simulated), 5 LAND, 7 BRAKE
        "FS_GCS_TIMEOUT": Param(5.0),
        "SYSID_MYGCS": Param(255, INT16),  # whose heartbeats the GCS failsafe watches
    }
    # What QGC's ArduPilot plugin and MAVProxy read on connecting (ArduCopter SITL values).
    listed_params: ClassVar[dict[str, Param]] = {
        "FORMAT_VERSION": Param(120, INT16),
        "FRAME_CLASS": Param(1, INT8),
        "FRAME_TYPE": Param(1, INT8),
        "ARMING_CHECK": Param(1, INT),
        "FLTMODE_CH": Param(5, INT8),
        "FLTMODE1": Param(7, INT8),
        "FLTMODE2": Param(9, INT8),
        "FLTMODE3": Param(6, INT8),
        "FLTMODE4": Param(3, INT8),
        "FLTMODE5": Param(5, INT8),
        "FLTMODE6": Param(0, INT8),
        "ANGLE_MAX": Param(3000, INT16),
        "WPNAV_SPEED_UP": Param(250.0),
        "WPNAV_SPEED_DN": Param(150.0),
        "WPNAV_RADIUS": Param(200.0),
        "LOIT_SPEED": Param(1250.0),
        "RTL_SPEED": Param(0.0),
        "FENCE_ENABLE": Param(0, INT8),
        "FENCE_TYPE": Param(7, INT8),
        "FENCE_ALT_MAX": Param(100.0),
        "FENCE_RADIUS": Param(300.0),
        "BATT_MONITOR": Param(4, INT8),
        "BATT_CAPACITY": Param(3300, INT),
        "BATT_LOW_VOLT": Param(10.5),
        "FS_THR_ENABLE": Param(1, INT8),
        "FS_BATT_ENABLE": Param(0, INT8),
        "SERIAL0_PROTOCOL": Param(2, INT8),
        "COMPASS_DEV_ID": Param(97539, INT),
        "COMPASS_OFS_X": Param(5.0),
        "COMPASS_OFS_Y": Param(13.0),
        "COMPASS_OFS_Z": Param(-18.0),
        "INS_ACC_ID": Param(2753028, INT),
        "INS_GYR_ID": Param(2752772, INT),
        "INS_ACCOFFS_X": Param(0.001),
        "INS_ACCOFFS_Y": Param(0.001),
        "INS_ACCOFFS_Z": Param(0.001),
        "STAT_BOOTCNT": Param(1, INT16),
        "STAT_RUNTIME": Param(0, INT),
    }

    def prearm_text(self, reason: str) -> str:
        return _PREARM[reason]

    def mode_refused_text(self, mode: FlightMode) -> str:
        return f"Mode change to {_NAMES[mode]} failed: requires position"  # mode_change_failed

    def accepts_setpoint(self, mode: FlightMode) -> bool:
        return mode in (FlightMode.OFFBOARD, FlightMode.TAKEOFF)  # dropped outside GUIDED

    def takeoff_altitude(
        self, p7: float, home_alt: float, params: dict[str, float]
    ) -> float | None:
        if not finite(p7) or p7 <= 0.0 or p7 > 1000.0:
            return None
        return p7  # param 7 is the height above home

    def default_takeoff_altitude(self, params: dict[str, float]) -> float:
        return 2.5

    def land_speed(self, params: dict[str, float]) -> float:
        return params["LAND_SPEED"] / 100.0  # cm/s

    def rtl_altitude(self, params: dict[str, float]) -> float:
        return params["RTL_ALT"] / 100  # cm

    def offboard_loss_timeout(self, params: dict[str, float]) -> None:
        return None  # GUIDED has no proof-of-life rule (the GCS failsafe: gcs_failsafe())

    def offboard_loss_mode(self, params: dict[str, float]) -> FlightMode:
        return FlightMode.HOLD  # never used: no offboard-loss rule

    def gcs_sysid(self, params: dict[str, float]) -> int:
        return int(params["SYSID_MYGCS"])  # GCS_MAVLINK::handle_heartbeat

    def gcs_failsafe(self, params: dict[str, float]) -> tuple[float, FlightMode] | None:
        action = int(params["FS_GCS_ENABLE"])  # Copter::failsafe_gcs_on_event
        if action == 0:
            return None
        mode = _GCS_FAILSAFE_MODE.get(action, FlightMode.RTL)  # SmartRTL: plain RTL here
        return params["FS_GCS_TIMEOUT"], mode

    def velocity_timeout(self, params: dict[str, float]) -> float:
        return params["GUID_TIMEOUT"]  # a velocity target is zeroed: stop and hold

    def disarm_delay(self, params: dict[str, float], after_flight: bool) -> float:
        return params["DISARM_DELAY"]

    def custom_mode(self, mode: FlightMode) -> int:
        if mode == FlightMode.TAKEOFF:
            return _MODES[FlightMode.OFFBOARD]  # a GUIDED takeoff is still GUIDED
        return _MODES[mode]

    def mode_from_command(self, p1: float, p2: float, p3: float) -> FlightMode | None:
        if not finite(p1, p2) or not (int(p1) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return None
        for mode, number in _MODES.items():
            if number == int(p2):
                return mode
        return None

    def mode_from_custom(self, base_mode: int, custom_mode: int) -> FlightMode | None:
        # Not by custom_mode(): a GUIDED takeoff also reports 4, but 4 asks for GUIDED.
        for mode, number in _MODES.items():
            if number == custom_mode:
                return mode
        return None

    def base_mode(self, mode: FlightMode, armed: bool) -> int:
        flags = (
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )  # fmt: skip
        if mode in _POSITION_CONTROLLED:
            flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        return flags | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)

    def system_status(self, ready: bool, armed: bool, in_air: bool, failsafe: bool) -> int:
        if failsafe:
            return mav.MAV_STATE_CRITICAL
        if not ready:
            return mav.MAV_STATE_BOOT
        return mav.MAV_STATE_ACTIVE if in_air else mav.MAV_STATE_STANDBY

    def decode_setpoint(self, msg: Message, yaw_now: float) -> Setpoint | None:
        # Any bit of a group ignores the whole group (GCS_MAVLink_Copter.cpp).
        mask = int(msg.type_mask)
        frame = int(msg.coordinate_frame)
        if frame not in (mav.MAV_FRAME_LOCAL_NED, *_OFFSET_FRAMES) or mask & FORCE_SET:
            return None
        use_pos = not (mask & POS_BITS)
        use_vel = not (mask & VEL_BITS)
        if not (use_pos or use_vel):
            return None  # acceleration-only targets are not simulated
        pos = vel = None
        if use_pos:
            if not finite(msg.x, msg.y, msg.z):
                return None
            x, y, z = float(msg.x), float(msg.y), float(msg.z)
            if frame in _BODY_FRAMES:
                x, y = rotate_yaw(x, y, yaw_now)
            pos = (x, y, z)
        if use_vel:
            vel = velocity_of(msg, 1000.0, yaw_now if frame in _BODY_FRAMES else None)
            if vel is None:
                return None  # ArduCopter stops on NaN or |v| > 1000; here: not acted on
        yaw, rate = yaw_of(msg, mask)
        if yaw is not None and frame in _BODY_FRAMES:
            yaw += yaw_now  # yaw is relative in body frames
        return Setpoint(pos, vel, yaw, rate, frame)

    def message_interval(self, known: bool, interval_s: float | None) -> tuple[int, int]:
        # GCS_MAVLINK::handle_command_get_message_interval: an id it has no ap_message for:
        # 0 ("not available") and FAILED; not streamed: -1 ("disabled"); else the interval it
        # keeps in ms, in µs; ACCEPTED.
        if not known:
            return 0, mav.MAV_RESULT_FAILED
        if interval_s is None or int(interval_s * 1000) == 0:
            return -1, mav.MAV_RESULT_ACCEPTED
        return int(interval_s * 1000) * 1000, mav.MAV_RESULT_ACCEPTED

    def capabilities(self) -> int:
        return (
            mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
            | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        )  # fmt: skip

    def encode_param(self, value: float, kind: int) -> float:
        return float(value)  # C cast

    def decode_param(self, carried: float, kind: int) -> float:
        """Rounded and held within the integer type, as ``AP_Param::set_float`` constrains
        it (a PARAM_SET of 1e30 to an AP_Int8 stores 127, not a value its type cannot hold)."""
        if kind in INTEGER_KINDS and math.isfinite(carried):
            low, high = _INT_RANGE[kind]
            return float(min(max(round(carried), low), high))
        return float(carried)
