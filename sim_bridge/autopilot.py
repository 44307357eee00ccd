"""One simulated autopilot: MAVLink in, MAVLink out, the vehicle model in between.

No sockets and no clock: the I/O layer calls :meth:`Autopilot.handle` with each decoded
message and the link it came on, and :meth:`Autopilot.tick` at the physics rate with the
simulated time; outgoing messages go to each link's ``send`` callback. Everything a persona
decides differently (modes, encodings, refusal results, setpoint rules, failsafes) is
asked of the persona or chosen by ``persona.name`` in the few rules below that differ.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim_bridge import telemetry
from sim_bridge.mavlink import Message, mav
from sim_bridge.modes import HOLDING, FlightMode
from sim_bridge.personas.base import Persona, Setpoint
from sim_bridge.vehicle import Target, VehicleLimits, VehicleState, step
from swarm_common.geodesy import GeoPoint, geodetic_to_ned, ned_to_geodetic

R = mav  # constants: MAV_RESULT_*, MAV_CMD_*, …

COMPONENT = mav.MAV_COMP_ID_AUTOPILOT1
FORCE_DISARM = 21196


@dataclass
class Link:
    """One MAVLink channel of the autopilot (the API port, the GCS port, a TCP client)."""

    name: str
    streams: telemetry.Streams
    send: Callable[[Message], None]


@dataclass
class Faults:
    """Faults injected into this vehicle (see :mod:`sim_bridge.faults`)."""

    telemetry_frozen: bool = False
    gps_lost: bool = False
    motor_failed: bool = False
    battery_low: bool = False


@dataclass
class AutopilotConfig:
    """Per-vehicle settings the fleet passes in."""

    ready_after: float = 5.0  # seconds from boot until GPS fix and estimator converged
    reboot_time: float = 3.0  # seconds the autopilot is silent while rebooting
    physics_hz: float = 50.0
    limits: VehicleLimits = field(default_factory=VehicleLimits)
    seed: int = 0


class Autopilot:
    """A PX4 or ArduCopter as seen on its MAVLink links."""

    def __init__(
        self, sysid: int, persona: Persona, home: GeoPoint, config: AutopilotConfig, now: float
    ) -> None:
        self.sysid = sysid
        self.persona = persona
        self.home = home
        self.config = config
        self.mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=COMPONENT)
        self.links: dict[str, Link] = {}
        self.params = {name: p.default for name, p in persona.params.items()}
        for key in ("SYSID_THISMAV", "MAV_SYS_ID"):
            if key in self.params:
                self.params[key] = sysid
        self.counters: Counter[str] = Counter()
        self.geo: GeoPoint | None = None  # set by the fleet each step, for telemetry
        self.geo_at = -math.inf
        self.reported: tuple[np.ndarray, np.ndarray] | None = None
        self.faults = Faults()
        self.rng = np.random.default_rng(config.seed + sysid)
        self._boot(now)

    # ----------------------------------------------------------------------------- state
    def _boot(self, now: float) -> None:
        self._now = now  # simulated time of the call being handled
        self.boot_time = now
        self.state = VehicleState()
        self.target = Target()
        self.mode = self.persona.boot_mode
        self.armed = False
        self.failsafe = False
        self.rebooting_until = -math.inf
        self.last_setpoint: float = -math.inf
        self.setpoint: Setpoint | None = None
        self.hold_point = np.zeros(3)
        self.takeoff_alt = 0.0
        self.rtl_phase = 0
        self.ground_since: float | None = now
        self.next_heartbeat = now
        self.armed_since = now

    @property
    def ready(self) -> bool:
        return self._now - self.boot_time >= self.config.ready_after and not self.rebooting

    @property
    def rebooting(self) -> bool:
        return self._now < self.rebooting_until

    @property
    def gps_ok(self) -> bool:
        return self._now - self.boot_time >= self.config.ready_after and not self.faults.gps_lost

    @property
    def motors_ok(self) -> bool:
        return not self.faults.motor_failed

    @property
    def battery_low(self) -> bool:
        return self.faults.battery_low or self.state.battery < 0.15

    @property
    def in_air(self) -> bool:
        return not self.state.on_ground

    def can_arm(self) -> bool:
        """Pre-arm checks: ready, GPS, motors, battery, on the ground, no failsafe."""
        return (
            self.ready and self.gps_ok and self.motors_ok and not self.battery_low
            and self.state.on_ground and not self.failsafe
        )  # fmt: skip

    def time_boot_ms(self) -> int:
        return max(0, int((self._now - self.boot_time) * 1000)) & 0xFFFFFFFF

    def _report(self) -> tuple[np.ndarray, np.ndarray]:
        # One noisy sample per step, shared by every message of that step.
        if self.reported is None:
            lim = self.config.limits
            pos = self.state.pos + (
                self.rng.normal(0, lim.noise_pos, 3) if lim.noise_pos > 0 else 0.0
            )
            vel = self.state.vel + (
                self.rng.normal(0, lim.noise_vel, 3) if lim.noise_vel > 0 else 0.0
            )
            self.reported = (pos, vel)
        return self.reported

    def reported_pos(self) -> np.ndarray:
        return self._report()[0]

    def reported_vel(self) -> np.ndarray:
        return self._report()[1]

    def geodetic(self) -> GeoPoint:
        """Reported position as latitude, longitude, altitude (from the fleet's batch
        conversion of this step when there is one)."""
        if self.geo_at == self._now and self.geo is not None:
            return self.geo
        pos = self.reported_pos()
        return ned_to_geodetic(pos[0], pos[1], pos[2], self.home)

    def battery_voltage_mv(self) -> int:
        return round(1000 * (14.0 + 2.8 * self.state.battery))

    def landed_state(self) -> int:
        if self.state.on_ground:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.mode == FlightMode.LAND or (self.mode == FlightMode.RTL and self.rtl_phase == 2):
            return mav.MAV_LANDED_STATE_LANDING
        if self.mode == FlightMode.TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
        return mav.MAV_LANDED_STATE_IN_AIR

    # --------------------------------------------------------------------------- sending
    def add_link(
        self, name: str, streams: telemetry.Streams, send: Callable[[Message], None]
    ) -> None:
        self.links[name] = Link(name, streams, send)

    def remove_link(self, name: str) -> None:
        self.links.pop(name, None)

    def _send(self, msg: Message, link: str | None = None) -> None:
        if self.rebooting:
            return
        for lk in self.links.values() if link is None else (self.links[link],):
            lk.send(msg)

    def _emit(self, msg_id: int, link: str | None = None) -> None:
        self._send(telemetry.BUILDERS[msg_id](self), link)

    def statustext(self, text: str, severity: int = mav.MAV_SEVERITY_WARNING) -> None:
        self._send(self.mav.statustext_encode(severity, text.encode()[:50]))

    def _ack(self, msg: Message, command: int, result: int, link: str) -> None:
        self.counters[f"ack_{result}"] += 1
        self._send(
            self.mav.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ),
            link,
        )

    # ------------------------------------------------------------------------ receiving
    def _for_us(self, msg: Message) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, self.sysid) or tc not in (0, COMPONENT):
            self.counters["ignored_other_target"] += 1
            return False
        return True

    def handle(self, msg: Message, link: str, now: float) -> None:
        """React to one decoded message that arrived on ``link``."""
        self._now = now
        if self.rebooting:
            return
        kind = msg.get_type()
        self.counters["rx"] += 1
        handler = _HANDLERS.get(kind)
        if handler is None:
            if kind.startswith("UNKNOWN") or kind == "BAD_DATA":
                self.counters["unknown_message"] += 1
            return
        handler(self, msg, link, now)

    def _on_command(self, msg: Message, link: str, now: float) -> None:
        if not self._for_us(msg):
            return
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            p += [float(msg.x), float(msg.y), float(msg.z)]
        else:
            p += [msg.param5, msg.param6, msg.param7]
        result = self._command(int(msg.command), p, msg, link, now)
        if result is not None:
            if result != R.MAV_RESULT_ACCEPTED:
                self.counters["command_refused"] += 1
            self._ack(msg, int(msg.command), result, link)

    def _command(self, cmd: int, p: list[float], msg: Message, link: str, now: float) -> int | None:
        if cmd == R.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(p[0], p[1])
        if cmd == R.MAV_CMD_DO_SET_MODE:
            mode = self.persona.mode_from_command(p[0], p[1], p[2])
            return R.MAV_RESULT_DENIED if mode is None else self.set_mode(mode, "command")
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(p[6])
        if cmd == R.MAV_CMD_NAV_LAND:
            return self.set_mode(FlightMode.LAND, "command")
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.set_mode(FlightMode.RTL, "command")
        if cmd == R.MAV_CMD_NAV_LOITER_UNLIM:
            return self.set_mode(FlightMode.HOLD, "command")
        if cmd == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return R.MAV_RESULT_DENIED
            return self.links[link].streams.set_interval(int(p[0]), p[1])
        if cmd in (
            R.MAV_CMD_REQUEST_MESSAGE,
            R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            R.MAV_CMD_GET_HOME_POSITION,
        ):
            return self._request_message(cmd, p[0], msg, link)
        if cmd == R.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if not math.isfinite(p[0]) or int(p[0]) != 1:
                return R.MAV_RESULT_DENIED
            if self.armed:
                return R.MAV_RESULT_TEMPORARILY_REJECTED
            self._ack(msg, cmd, R.MAV_RESULT_ACCEPTED, link)
            self.reboot(now)
            return None
        return R.MAV_RESULT_UNSUPPORTED

    def _request_message(self, cmd: int, p1: float, msg: Message, link: str) -> int | None:
        wanted = {
            R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: telemetry.AUTOPILOT_VERSION,
            R.MAV_CMD_GET_HOME_POSITION: telemetry.HOME_POSITION,
        }.get(cmd)
        if wanted is None:
            if not math.isfinite(p1):
                return R.MAV_RESULT_DENIED
            wanted = int(p1)
        if wanted not in telemetry.BUILDERS:
            return R.MAV_RESULT_UNSUPPORTED
        self._ack(msg, cmd, R.MAV_RESULT_ACCEPTED, link)
        self._emit(wanted, link)
        return None  # acknowledged before the message, as PX4 does

    def _arm_disarm(self, p1: float, p2: float) -> int:
        if not math.isfinite(p1) or p1 not in (0.0, 1.0):
            return R.MAV_RESULT_DENIED
        forced = math.isfinite(p2) and round(p2) == FORCE_DISARM
        if p1 == 1.0:
            if self.armed:
                return R.MAV_RESULT_ACCEPTED
            if not self.can_arm():
                self.statustext("Arming denied: pre-arm checks failed")
                return self.persona.arm_refused
            self.arm(True, "command")
            return R.MAV_RESULT_ACCEPTED
        if self.in_air and not forced:
            return self.persona.arm_refused
        self.arm(False, "command")
        return R.MAV_RESULT_ACCEPTED

    def _takeoff(self, p7: float) -> int:
        if self.persona.name == "px4":
            if not self.ready or not self.gps_ok:
                return R.MAV_RESULT_TEMPORARILY_REJECTED
            alt = self.params["MIS_TAKEOFF_ALT"]
            if math.isfinite(p7) and p7 - self.home.alt_m > 0.5:
                alt = p7 - self.home.alt_m  # PX4's param 7 is an AMSL altitude
            self.takeoff_alt = alt
            return self.set_mode(FlightMode.TAKEOFF, "command")
        # ArduCopter: armed, landed, in GUIDED, param 7 is the altitude above home.
        if not (self.armed and self.state.on_ground and self.mode == FlightMode.OFFBOARD):
            return R.MAV_RESULT_FAILED
        if not math.isfinite(p7) or p7 <= 0.0 or p7 > 1000.0:
            return R.MAV_RESULT_DENIED
        self.takeoff_alt = p7
        self._enter(FlightMode.TAKEOFF)
        return R.MAV_RESULT_ACCEPTED

    def _on_set_mode(self, msg: Message, link: str, now: float) -> None:
        if msg.target_system not in (0, self.sysid):
            self.counters["ignored_other_target"] += 1
            return
        mode = self.persona.mode_from_custom(int(msg.base_mode), int(msg.custom_mode))
        if mode is not None:
            self.set_mode(mode, "SET_MODE")

    def set_mode(self, mode: FlightMode, reason: str) -> int:
        """Switch mode if this autopilot would; the MAV_RESULT a command gets for it."""
        refused = (
            R.MAV_RESULT_TEMPORARILY_REJECTED if self.persona.name == "px4" else R.MAV_RESULT_FAILED
        )
        needs_position = mode in (
            FlightMode.OFFBOARD,
            FlightMode.POSITION,
            FlightMode.HOLD,
            FlightMode.RTL,
            FlightMode.TAKEOFF,
            FlightMode.MISSION,
        )
        if needs_position and not (self.ready and self.gps_ok):
            return refused
        # PX4 wants proof of life for OFFBOARD: a setpoint younger than COM_OF_LOSS_T.
        stale = self._now - self.last_setpoint > self.params.get("COM_OF_LOSS_T", math.inf)
        if mode == FlightMode.OFFBOARD and self.persona.name == "px4" and stale:
            return refused
        if mode == FlightMode.TAKEOFF and self.takeoff_alt <= 0:
            self.takeoff_alt = self.params.get("MIS_TAKEOFF_ALT", 2.5)
        self._enter(mode)
        return R.MAV_RESULT_ACCEPTED

    def _enter(self, mode: FlightMode) -> None:
        changed = mode != self.mode
        self.mode = mode
        self.hold_point = self.state.pos.copy()
        self.rtl_phase = 0
        if mode == FlightMode.OFFBOARD and self.persona.name == "ardupilot":
            self.setpoint = None  # GUIDED starts by holding position
        if changed:
            for lk in self.links:
                self._emit(telemetry.HEARTBEAT, lk)  # clients see the new mode at once

    def arm(self, on: bool, reason: str) -> None:
        self.armed = on
        self.state.thrust = on and self.motors_ok
        self.armed_since = self._now
        self.hold_point = self.state.pos.copy()
        self.statustext(("Armed" if on else "Disarmed") + f" by {reason}", mav.MAV_SEVERITY_INFO)

    def _on_setpoint(self, msg: Message, link: str, now: float) -> None:
        if not self._for_us(msg):
            return
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            msg = self._global_to_local(msg)
            if msg is None:
                self.counters["setpoint_rejected"] += 1
                return
        sp = self.persona.decode_setpoint(msg, self.state.yaw)
        if sp is None:
            self.counters["setpoint_rejected"] += 1
            return
        if self.persona.name == "ardupilot" and self.mode not in (
            FlightMode.OFFBOARD,
            FlightMode.TAKEOFF,
        ):
            self.counters["setpoint_ignored_mode"] += 1  # ArduPilot drops them outside GUIDED
            return
        if (
            sp.frame
            in (
                mav.MAV_FRAME_LOCAL_OFFSET_NED,
                mav.MAV_FRAME_BODY_NED,
                mav.MAV_FRAME_BODY_OFFSET_NED,
            )
            and sp.position is not None
        ):
            sp = Setpoint(
                tuple(np.asarray(sp.position) + self.state.pos),
                sp.velocity,
                sp.yaw,
                sp.yaw_rate,
                sp.frame,
            )
        self.last_setpoint = now  # PX4 counts these as proof of life in any mode
        self.setpoint = sp
        self.counters["setpoint_accepted"] += 1

    def _global_to_local(self, msg: Message) -> Message | None:
        if msg.coordinate_frame not in (
            mav.MAV_FRAME_GLOBAL_INT,
            mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        ):
            return None
        use_pos = (int(msg.type_mask) & 0b111) != 0b111
        x = y = z = 0.0
        if use_pos:
            if not all(math.isfinite(v) for v in (msg.lat_int, msg.lon_int, msg.alt)):
                return None
            alt = msg.alt + (
                self.home.alt_m if msg.coordinate_frame != mav.MAV_FRAME_GLOBAL_INT else 0.0
            )
            x, y, z = geodetic_to_ned(msg.lat_int / 1e7, msg.lon_int / 1e7, alt, self.home)
        return mav.MAVLink_set_position_target_local_ned_message(
            msg.time_boot_ms, msg.target_system, msg.target_component, mav.MAV_FRAME_LOCAL_NED,
            msg.type_mask, x, y, z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw,
            msg.yaw_rate,
        )  # fmt: skip

    def _on_param(self, msg: Message, link: str, now: float) -> None:
        if not self._for_us(msg):
            return
        names = list(self.params)
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for i in range(len(names)):
                self._param_value(names[i], i, link)
            return
        if kind == "PARAM_REQUEST_READ":
            name = (
                msg.param_id
                if msg.param_index < 0
                else (names[msg.param_index] if msg.param_index < len(names) else None)
            )
        else:  # PARAM_SET
            name = msg.param_id
        if name not in self.params:
            self.counters["param_unknown"] += 1
            return
        if kind == "PARAM_SET":
            spec = self.persona.params[name]
            value = self.persona.decode_param(float(msg.param_value), spec.kind)
            if not math.isfinite(value):
                self.counters["param_rejected"] += 1
            else:
                self.params[name] = value
        self._param_value(name, names.index(name), link)

    def _param_value(self, name: str, index: int, link: str) -> None:
        spec = self.persona.params[name]
        carried = self.persona.encode_param(self.params[name], spec.kind)
        self._send(
            self.mav.param_value_encode(name.encode(), carried, spec.kind, len(self.params), index),
            link,
        )

    def _on_request_data_stream(self, msg: Message, link: str, now: float) -> None:
        if not self._for_us(msg):
            return
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        groups = (
            telemetry.DATA_STREAMS.values()
            if msg.req_stream_id == mav.MAV_DATA_STREAM_ALL
            else [telemetry.DATA_STREAMS.get(msg.req_stream_id, ())]
        )
        for group in groups:
            for msg_id in group:
                self.links[link].streams.set_rate(msg_id, rate)

    def _on_mission_request_list(self, msg: Message, link: str, now: float) -> None:
        if self._for_us(msg):
            self._send(
                self.mav.mission_count_encode(
                    msg.get_srcSystem(), msg.get_srcComponent(), 0, getattr(msg, "mission_type", 0)
                ),
                link,
            )

    def _on_timesync(self, msg: Message, link: str, now: float) -> None:
        if msg.tc1 == 0:
            self._send(self.mav.timesync_encode(int(now * 1e9), msg.ts1), link)

    # ---------------------------------------------------------------------------- time
    def reboot(self, now: float) -> None:
        """Reboot: silent for ``reboot_time``, then boot afresh (in the air, it falls)."""
        pos, vel, on_ground = self.state.pos.copy(), self.state.vel.copy(), self.state.on_ground
        self._boot(now + self.config.reboot_time)
        self.state.pos, self.state.vel, self.state.on_ground = pos, vel, on_ground
        self.rebooting_until = now + self.config.reboot_time
        self._now = now

    def tick(self, now: float, dt: float) -> None:
        """Advance physics by ``dt`` to ``now``, run the failsafes, send what is due."""
        self.advance(now, dt)
        self.send_due(now)

    def advance(self, now: float, dt: float) -> None:
        """Physics, failsafes and mode logic for one step (nothing sent but events)."""
        self._now = now
        if not self.rebooting:
            self._failsafes(now)
            self._guidance(now)
        self.state.thrust = self.armed and self.motors_ok and not self.rebooting
        self.state = step(self.state, self.target, self.config.limits, dt)
        self._ground_checks(now)
        self.reported = None

    def send_due(self, now: float) -> None:
        """Heartbeat and the telemetry due on each link at ``now``."""
        self._now = now
        if self.rebooting:
            return
        if now + 1e-9 >= self.next_heartbeat:
            self.next_heartbeat = max(self.next_heartbeat + 1.0, now + 0.5)
            self._emit(telemetry.HEARTBEAT)
        if self.faults.telemetry_frozen:
            return
        for name, lk in self.links.items():
            for msg_id in lk.streams.due(now):
                self._emit(msg_id, name)

    def _failsafes(self, now: float) -> None:
        if self.faults.motor_failed and self.armed:
            self.statustext("Motor failure: disarming", mav.MAV_SEVERITY_CRITICAL)
            self.arm(False, "motor failure")
        if not self.armed or self.state.on_ground:
            self.failsafe = False
            return
        if (self.faults.gps_lost or self.battery_low) and self.mode != FlightMode.LAND:
            self.failsafe = True
            self.statustext(
                "Failsafe: " + ("GPS lost" if self.faults.gps_lost else "battery low") + ", landing"
            )
            self._enter(FlightMode.LAND)
            return
        if (
            self.mode == FlightMode.OFFBOARD
            and self.persona.name == "px4"
            and now - self.last_setpoint > self.params["COM_OF_LOSS_T"]
        ):
            action = int(self.params["COM_OBL_RC_ACT"])
            fallback = {
                0: FlightMode.POSITION,
                1: FlightMode.ALTITUDE,
                2: FlightMode.HOLD,
                3: FlightMode.RTL,
                4: FlightMode.LAND,
                5: FlightMode.HOLD,
            }.get(action, FlightMode.HOLD)
            self.statustext(f"Failsafe: offboard lost, switching to {fallback.value}")
            self.counters["offboard_loss_failsafe"] += 1
            self._enter(fallback)

    def _guidance(self, now: float) -> None:
        """Turn the mode into a target for the vehicle model."""
        m = self.mode
        t = Target()
        s = self.state
        if m in HOLDING:
            t.position = self.hold_point.copy()
        elif m == FlightMode.TAKEOFF:
            t.position = np.array([self.hold_point[0], self.hold_point[1], -self.takeoff_alt])
            if s.pos[2] <= -self.takeoff_alt + 0.1:
                if self.persona.name == "px4":
                    self._enter(FlightMode.HOLD)
                else:
                    self.mode = FlightMode.OFFBOARD  # ArduCopter: still GUIDED, now holding
                    self.hold_point = np.array([s.pos[0], s.pos[1], -self.takeoff_alt])
                    self.setpoint = None
        elif m == FlightMode.LAND:
            t.position = np.array([self.hold_point[0], self.hold_point[1], s.pos[2]])
            t.velocity = np.array([0.0, 0.0, self._land_speed()])
        elif m == FlightMode.RTL:
            t = self._rtl_target()
        elif m == FlightMode.OFFBOARD:
            t = self._offboard_target(now)
        self.target = t

    def _land_speed(self) -> float:
        if self.persona.name == "px4":
            return self.params["MPC_LAND_SPEED"]
        return self.params["LAND_SPEED"] / 100.0

    def _rtl_target(self) -> Target:
        s = self.state
        alt = (
            self.params["RTL_RETURN_ALT"]
            if self.persona.name == "px4"
            else self.params["RTL_ALT"] / 100
        )
        if self.rtl_phase == 0:  # climb
            if -s.pos[2] >= alt - 0.5:
                self.rtl_phase = 1
            return Target(
                position=np.array([self.hold_point[0], self.hold_point[1], -max(alt, -s.pos[2])])
            )
        if self.rtl_phase == 1:  # go home
            if math.hypot(s.pos[0], s.pos[1]) < 1.0:
                self.rtl_phase = 2
            return Target(position=np.array([0.0, 0.0, -alt]))
        return Target(
            position=np.array([0.0, 0.0, s.pos[2]]),
            velocity=np.array([0.0, 0.0, self._land_speed()]),
        )

    def _offboard_target(self, now: float) -> Target:
        sp = self.setpoint
        if sp is None:
            return Target(position=self.hold_point.copy())
        if (
            self.persona.name == "ardupilot"
            and sp.velocity is not None
            and sp.position is None
            and now - self.last_setpoint > self.params["GUID_TIMEOUT"]
        ):
            # GUID_TIMEOUT: a velocity target is zeroed; the vehicle stops and holds.
            self.counters["guided_timeout"] += 1
            self.hold_point = self.state.pos.copy()
            self.setpoint = None
            return Target(position=self.hold_point.copy())
        return Target(
            position=None if sp.position is None else np.asarray(sp.position),
            velocity=None if sp.velocity is None else np.asarray(sp.velocity),
            yaw=sp.yaw, yaw_rate=sp.yaw_rate,
        )  # fmt: skip

    def _ground_checks(self, now: float) -> None:
        s = self.state
        if not s.on_ground:
            self.ground_since = None
            return
        if self.ground_since is None:
            self.ground_since = now
            if self.armed and self.mode == FlightMode.LAND and self.persona.name == "ardupilot":
                self.arm(False, "landing")
                return
        if not self.armed:
            return
        climbing = (self.target.velocity is not None and self.target.velocity[2] < -0.05) or (
            self.target.position is not None and self.target.position[2] < -0.3
        )
        if climbing:
            self.ground_since = now
            return
        if self.persona.name == "px4":
            landed_after_flight = self.mode in (FlightMode.LAND, FlightMode.RTL)
            delay = (
                self.params["COM_DISARM_LAND"]
                if landed_after_flight
                else self.params["COM_DISARM_PRFLT"]
            )
        else:
            delay = self.params["DISARM_DELAY"]
        if delay > 0 and now - max(self.ground_since, self.armed_since) >= delay:
            self.arm(False, "auto disarm")


_HANDLERS: dict[str, Callable[[Autopilot, Message, str, float], None]] = {
    "COMMAND_LONG": Autopilot._on_command,
    "COMMAND_INT": Autopilot._on_command,
    "SET_MODE": Autopilot._on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": Autopilot._on_setpoint,
    "SET_POSITION_TARGET_GLOBAL_INT": Autopilot._on_setpoint,
    "PARAM_REQUEST_LIST": Autopilot._on_param,
    "PARAM_REQUEST_READ": Autopilot._on_param,
    "PARAM_SET": Autopilot._on_param,
    "REQUEST_DATA_STREAM": Autopilot._on_request_data_stream,
    "MISSION_REQUEST_LIST": Autopilot._on_mission_request_list,
    "TIMESYNC": Autopilot._on_timesync,
}
