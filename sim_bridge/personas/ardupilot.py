"""ArduCopter persona (facts: ../shared/reference/mavlink.md §1.3, §3)."""

from __future__ import annotations

from typing import ClassVar

from sim_bridge.mavlink import Message, mav
from sim_bridge.modes import FlightMode
from sim_bridge.personas.base import (
    FORCE_SET,
    POS_BITS,
    VEL_BITS,
    Param,
    Persona,
    Setpoint,
    finite,
    rotate_yaw,
    velocity_of,
    yaw_of,
)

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


class ArduPilot(Persona):
    name = "ardupilot"
    autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    arm_refused = mav.MAV_RESULT_FAILED
    mode_refused = mav.MAV_RESULT_FAILED
    boot_mode = FlightMode.STABILIZED
    ready_after = 30.0  # a real ArduCopter SITL takes about 40 s
    # Like a real ArduCopter on TCP/serial: nothing streams until a client asks.
    api_stream_hz: ClassVar[dict[int, float]] = {}
    gcs_stream_hz: ClassVar[dict[int, float]] = {}
    serial_stream_hz: ClassVar[dict[int, float]] = {}
    guided_takeoff = True  # a GUIDED takeoff: armed, landed, in GUIDED; ends in GUIDED
    offboard_entry_holds = True  # GUIDED starts by holding position
    disarms_on_touchdown = True  # in LAND
    sysid_params: ClassVar[tuple[str, ...]] = ("SYSID_THISMAV",)
    params: ClassVar[dict[str, Param]] = {
        "GUID_TIMEOUT": Param(3.0),
        "DISARM_DELAY": Param(10, INT),
        "RTL_ALT": Param(1500.0),  # centimetres
        "LAND_SPEED": Param(50.0),  # cm/s
        "WPNAV_SPEED": Param(1000.0),
        "PILOT_SPEED_UP": Param(250.0),
        "SYSID_THISMAV": Param(1, INT),
        "FS_GCS_ENABLE": Param(0, INT),
    }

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
        return None  # GUIDED has no proof-of-life rule (FS_GCS_ENABLE is not simulated)

    def offboard_loss_mode(self, params: dict[str, float]) -> FlightMode:
        return FlightMode.HOLD  # never used: no offboard-loss rule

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

    def capabilities(self) -> int:
        return (
            mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        )  # fmt: skip

    def encode_param(self, value: float, kind: int) -> float:
        return float(value)  # C cast

    def decode_param(self, carried: float, kind: int) -> float:
        return float(round(carried)) if kind == INT else float(carried)
