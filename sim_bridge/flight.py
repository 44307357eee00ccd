"""Flight behaviour of one simulated autopilot: modes, arming, guidance, failsafes.

No MAVLink parsing and no sockets: :mod:`sim_bridge.mavlink_handler` turns commands into
calls here and gets MAV_RESULT codes back; events the links should hear (a status text,
a mode change) go out through :class:`FlightEvents`. Every rule that differs between
autopilots is asked of the persona.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from sim_bridge.faults import Faults
from sim_bridge.mavlink import mav
from sim_bridge.modes import HOLDING, FlightMode
from sim_bridge.personas.base import Persona, Setpoint
from sim_bridge.realism import Disturbance, RealismNumbers
from sim_bridge.vehicle import Target, VehicleLimits, VehicleState, step
from swarm_common.geodesy import GeoPoint, geodetic_to_ned, ned_to_geodetic

NEEDS_POSITION = {
    FlightMode.OFFBOARD, FlightMode.POSITION, FlightMode.HOLD, FlightMode.RTL,
    FlightMode.TAKEOFF, FlightMode.MISSION,
}  # fmt: skip
GYRO_NOISE = 0.002  # rad/s, standard deviation of the simulated gyro's noise
IMU_BLOCK = 64  # steps of gyro noise drawn at once
_OFFSET_FRAMES = (
    mav.MAV_FRAME_LOCAL_OFFSET_NED,
    mav.MAV_FRAME_BODY_NED,
    mav.MAV_FRAME_BODY_OFFSET_NED,
)


@dataclass
class SimAutopilotSettings:
    """Per-vehicle settings of a simulated autopilot (the fleet passes them in)."""

    ready_after: float = 5.0  # seconds from boot until the position estimate is ready
    gps_after: float | None = None  # seconds from boot until a 3D GPS fix (None: ready_after)
    reboot_time: float = 3.0  # seconds the autopilot is silent while rebooting
    physics_hz: float = 50.0
    limits: VehicleLimits = field(default_factory=VehicleLimits)
    seed: int = 0
    realism: RealismNumbers | None = None  # take-off drift and tracking error; None: off
    realism_seed: int = 0


class FlightEvents(Protocol):
    """What the flight tells its MAVLink side."""

    def statustext(self, text: str, severity: int) -> None: ...

    def mode_changed(self) -> None: ...


class Flight:
    """The vehicle and what its autopilot makes of it, stepped in simulated time."""

    def __init__(
        self, sysid: int, persona: Persona, home: GeoPoint, settings: SimAutopilotSettings,
        faults: Faults, counters: Counter[str], events: FlightEvents, now: float,
    ) -> None:  # fmt: skip
        self.sysid = sysid
        self.persona = persona
        self.home = home
        self.settings = settings
        self.faults = faults
        self.counters = counters
        self.events = events
        self.params = persona.initial_params(sysid)
        self.rng = np.random.default_rng(settings.seed + sysid)
        self.imu_rng = np.random.default_rng((settings.seed + sysid) * 7919 + 17)
        self.body_rates = (0.0, 0.0, 0.0)  # rad/s, roll, pitch and yaw rates as measured
        # The reported position in WGS-84 at ``geo_at``, set by the fleet each step for
        # telemetry (:meth:`set_geodetic`): as floats, and as a point once asked for one.
        self.geo: GeoPoint | None = None
        self.geo_lla = (0.0, 0.0, 0.0)
        self.geo_at = -math.inf
        self.reported: tuple[np.ndarray, np.ndarray] | None = None
        # The step's report as Python floats, made once for every builder of the step.
        self._floats: tuple[object, list[float], list[float]] | None = None
        # Gyro noise drawn ahead, in draw order (floats: nothing for the collector to count);
        # the first block is shorter by the system id, so a fleet's vehicles draw in turns.
        self._imu_noise: list[float] = []
        self._imu_at = 0
        self._imu_steps = 1 + sysid % IMU_BLOCK
        self.disturbance = (
            None
            if settings.realism is None
            else Disturbance(settings.realism, settings.realism_seed, sysid)
        )
        self._boot(now)

    # ----------------------------------------------------------------------------- state
    def _boot(self, now: float) -> None:
        self.now = now  # simulated time of the call being handled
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
        self.rtl_phase = 0  # 0 climb, 1 return, 2 land
        self.ground_since: float | None = now
        self.armed_since = now
        self.gcs_seen_at: float | None = None  # the GCS failsafe's heartbeat (never: None)
        self.gcs_failsafe = False

    @property
    def ready(self) -> bool:
        return self.now - self.boot_time >= self.settings.ready_after and not self.rebooting

    @property
    def rebooting(self) -> bool:
        return self.now < self.rebooting_until

    @property
    def gps_ok(self) -> bool:
        """A 3D GPS fix: from ``gps_after``, while the estimator may still be settling."""
        after = self.settings.gps_after
        after = (
            self.settings.ready_after if after is None else min(after, self.settings.ready_after)
        )
        return self.now - self.boot_time >= after and not self.faults.gps_lost

    @property
    def position_for_modes(self) -> bool:
        """Position good enough to switch to a mode that needs one: the settled estimate,
        or (where the persona allows it) a GPS fix while the estimator still settles."""
        if self.persona.modes_need_estimate:
            return self.ready and self.gps_ok
        return self.gps_ok and not self.rebooting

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
        return self.arm_blocker() is None and self.state.on_ground

    def arm_blocker(self) -> str | None:
        """The first pre-arm check that fails ("gps", "position" (the estimator is still
        settling), "motors", "battery", "failsafe"; :meth:`Persona.prearm_text` words it),
        or None."""
        if not self.gps_ok:
            return "gps"
        if not self.ready:
            return "position"
        if not self.motors_ok:
            return "motors"
        if self.battery_low:
            return "battery"
        return "failsafe" if self.failsafe else None

    # ------------------------------------------------------------------------ reports
    def _report(self) -> tuple[np.ndarray, np.ndarray]:
        # One noisy sample per step, shared by every message of that step.
        if self.reported is None:
            lim = self.settings.limits
            pos = self.state.pos + (
                self.rng.normal(0, lim.noise_pos, 3) if lim.noise_pos > 0 else 0.0
            )
            vel = self.state.vel + (
                self.rng.normal(0, lim.noise_vel, 3) if lim.noise_vel > 0 else 0.0
            )
            if self.disturbance is not None:
                vel = vel + self.disturbance.drift  # truth moves at it too
            self.reported = (pos, vel)
        return self.reported

    def reported_pos(self) -> np.ndarray:
        return self._report()[0]

    def reported_vel(self) -> np.ndarray:
        return self._report()[1]

    def reported_floats(self) -> tuple[list[float], list[float]]:
        """The step's reported position and velocity as lists of Python floats (the same
        values), converted once a step however many messages read them."""
        rep = self._report()
        cached = self._floats
        if cached is None or cached[0] is not rep:
            self._floats = cached = (rep, rep[0].tolist(), rep[1].tolist())
        return cached[1], cached[2]

    def set_geodetic(self, lat_deg: float, lon_deg: float, alt_m: float, now: float) -> None:
        """The reported position in WGS-84 for step ``now`` (the fleet's batch conversion)."""
        self.geo_lla, self.geo, self.geo_at = (lat_deg, lon_deg, alt_m), None, now

    def geodetic(self) -> GeoPoint:
        """Reported position as latitude, longitude, altitude (from the fleet's batch
        conversion of this step when there is one)."""
        if self.geo_at == self.now:
            if self.geo is None:
                self.geo = GeoPoint(*self.geo_lla)
            return self.geo
        pos = self.reported_pos()
        return ned_to_geodetic(pos[0], pos[1], pos[2], self.home)

    def geodetic_lla(self) -> tuple[float, float, float]:
        """:meth:`geodetic` as (latitude, longitude, altitude) floats, without making a
        point from the fleet's conversion (the telemetry builders' form)."""
        if self.geo_at == self.now and self.geo is None:
            return self.geo_lla
        g = self.geodetic()
        return g.lat_deg, g.lon_deg, g.alt_m

    # ------------------------------------------------------------------------ requests
    def request_arm(self, on: bool, forced: bool) -> int:
        """ARM_DISARM: the MAV_RESULT (disarming in the air only when ``forced``)."""
        if on:
            if self.armed:
                return mav.MAV_RESULT_ACCEPTED
            if not self.can_arm():
                reason = self.arm_blocker()
                if reason is not None:
                    text = self.persona.prearm_text(reason)
                    self.events.statustext(text, mav.MAV_SEVERITY_CRITICAL)
                return self.persona.arm_refused
            self.arm(True, "command")
            return mav.MAV_RESULT_ACCEPTED
        if self.in_air and not forced:
            return self.persona.arm_refused
        self.arm(False, "command")
        return mav.MAV_RESULT_ACCEPTED

    def takeoff(self, p7: float) -> int:
        """NAV_TAKEOFF with param 7: the MAV_RESULT."""
        p = self.persona
        if p.guided_takeoff:
            if not (self.armed and self.state.on_ground and self.mode == FlightMode.OFFBOARD):
                return p.mode_refused
            alt = p.takeoff_altitude(p7, self.home.alt_m, self.params)
            if alt is None:
                return mav.MAV_RESULT_DENIED
            self.takeoff_alt = alt
            self.enter(FlightMode.TAKEOFF)
            return mav.MAV_RESULT_ACCEPTED
        if not self.ready or not self.gps_ok:
            return p.mode_refused
        alt = p.takeoff_altitude(p7, self.home.alt_m, self.params)
        if alt is None:
            return mav.MAV_RESULT_DENIED
        self.takeoff_alt = alt
        return self.set_mode(FlightMode.TAKEOFF, "command")

    def reposition(self, lat: float, lon: float, alt: float, change_mode: bool) -> int:
        """DO_REPOSITION to ``lat``, ``lon`` (degrees), ``alt`` (m AMSL), NaN for unset: the
        MAV_RESULT. Flown in the persona's :attr:`~Persona.reposition_mode` (switched to
        with ``change_mode``); armed and in the air only (on the ground nothing moves, as
        a landed GUIDED or Hold does not). Param 1 (speed) and 4 (yaw) are not simulated."""
        p = self.persona
        mode = p.reposition_mode
        in_mode = self.mode == mode or (self.mode == FlightMode.TAKEOFF and p.guided_takeoff)
        whole = math.isfinite(lat) and math.isfinite(lon) and (lat, lon) != (0.0, 0.0)
        if p.reposition_strict and (
            not (in_mode or change_mode) or not whole or not math.isfinite(alt)
        ):
            return mav.MAV_RESULT_DENIED
        if math.isfinite(lat) != math.isfinite(lon):
            lat = lon = math.nan  # half a point: no point (Navigator needs both)
        if math.isfinite(lat) and not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            return mav.MAV_RESULT_DENIED
        if not in_mode:
            if not change_mode:
                return mav.MAV_RESULT_ACCEPTED  # PX4: taken, applied only in Hold
            result = self.set_mode(mode, "reposition")
            if result != mav.MAV_RESULT_ACCEPTED:
                return result
        if not self.armed or not self.in_air:
            self.counters["reposition_on_ground"] += 1
            return mav.MAV_RESULT_ACCEPTED
        here = self.state.pos
        north, east, down = here
        if math.isfinite(lat):
            north, east, _ = geodetic_to_ned(lat, lon, self.home.alt_m, self.home)
        if math.isfinite(alt):
            down = self.home.alt_m - alt
        point = np.array([north, east, down], dtype=float)
        if not np.isfinite(point).all():
            return mav.MAV_RESULT_DENIED
        self.counters["reposition"] += 1
        if mode in HOLDING:
            self.hold_point = point
        else:
            if self.mode == FlightMode.TAKEOFF:
                self.enter(mode)  # a GUIDED takeoff goes on to the point instead
            self.setpoint = Setpoint(tuple(point), None, None, None, mav.MAV_FRAME_LOCAL_NED)
        return mav.MAV_RESULT_ACCEPTED

    def set_mode(self, mode: FlightMode, reason: str) -> int:
        """Switch mode if this autopilot would; the MAV_RESULT a command gets for it."""
        # OFFBOARD may want proof of life: a setpoint younger than the loss timeout.
        timeout = self.persona.offboard_loss_timeout(self.params)
        stale = timeout is not None and self.now - self.last_setpoint > timeout
        if (mode in NEEDS_POSITION and not self.position_for_modes) or (
            mode == FlightMode.OFFBOARD and stale
        ):
            self.events.statustext(self.persona.mode_refused_text(mode), mav.MAV_SEVERITY_WARNING)
            return self.persona.mode_refused
        if mode == FlightMode.TAKEOFF and self.takeoff_alt <= 0:
            self.takeoff_alt = self.persona.default_takeoff_altitude(self.params)
        self.enter(mode)
        return mav.MAV_RESULT_ACCEPTED

    def enter(self, mode: FlightMode) -> None:
        """Switch to ``mode`` now, holding where the vehicle is."""
        changed = mode != self.mode
        self.mode = mode
        self.hold_point = self.state.pos.copy()
        self.rtl_phase = 0
        if mode == FlightMode.OFFBOARD and self.persona.offboard_entry_holds:
            self.setpoint = None
        if changed:
            self.events.mode_changed()  # clients see the new mode at once

    def arm(self, on: bool, reason: str) -> None:
        self.armed = on
        self.state.thrust = on and self.motors_ok
        self.armed_since = self.now
        self.hold_point = self.state.pos.copy()
        self.events.statustext(
            ("Armed" if on else "Disarmed") + f" by {reason}", mav.MAV_SEVERITY_INFO
        )

    def take_setpoint(self, sp: Setpoint, now: float) -> None:
        """A decoded setpoint in local NED (offset and body frames still relative)."""
        if not self.persona.accepts_setpoint(self.mode):
            self.counters["setpoint_ignored_mode"] += 1
            return
        if sp.frame in _OFFSET_FRAMES and sp.position is not None:
            sp = Setpoint(
                tuple(np.asarray(sp.position) + self.state.pos),
                sp.velocity,
                sp.yaw,
                sp.yaw_rate,
                sp.frame,
            )
        self.last_setpoint = now  # proof of life for the offboard-loss rule, in any mode
        self.setpoint = sp
        self.counters["setpoint_accepted"] += 1

    def heard_heartbeat(self, sysid: int, now: float) -> None:
        """A HEARTBEAT from ``sysid``: the GCS failsafe's, when it is the one it watches."""
        if sysid == self.persona.gcs_sysid(self.params):
            self.gcs_seen_at = now

    # ---------------------------------------------------------------------------- time
    def reboot(self, now: float) -> None:
        """Reboot: silent for ``reboot_time``, then boot afresh (in the air, it falls)."""
        pos, vel, on_ground = self.state.pos.copy(), self.state.vel.copy(), self.state.on_ground
        self._boot(now + self.settings.reboot_time)
        self.state.pos, self.state.vel, self.state.on_ground = pos, vel, on_ground
        self.rebooting_until = now + self.settings.reboot_time
        self.now = now

    def advance(self, now: float, dt: float) -> None:
        """Physics, failsafes and mode logic for one step (nothing sent but events)."""
        self.now = now
        rebooting = now < self.rebooting_until  # self.rebooting, asked once
        if not rebooting:
            self._failsafes(now)
            self._guidance(now)
        self.state.thrust = self.armed and not self.faults.motor_failed and not rebooting
        roll, pitch = self.state.roll, self.state.pitch
        drift = self._disturb(dt)
        was_on_ground = self.state.on_ground
        self.state = step(self.state, self.target, self.settings.limits, dt, drift)
        if self.disturbance is not None and was_on_ground and self.in_air and self.armed:
            self.disturbance.lift_off()
        # Body rates as a gyro reads them: the attitude's change plus a little sensor noise.
        noise = self._gyro_noise()
        self.body_rates = (
            (self.state.roll - roll) / dt + noise[0],
            (self.state.pitch - pitch) / dt + noise[1],
            self.state.yaw_rate + noise[2],
        )
        self._ground_checks(now)
        self.reported = None

    def _gyro_noise(self) -> tuple[float, float, float]:
        """This step's three gyro noise samples: the generator's next three normals, drawn
        up to :data:`IMU_BLOCK` steps at a time (the same numbers, in the same order, as
        one draw of three a step: a normal draw consumes the stream sample by sample)."""
        at, noise = self._imu_at, self._imu_noise
        if at >= len(noise):
            self._imu_noise = noise = self.imu_rng.normal(
                0.0, GYRO_NOISE, 3 * self._imu_steps
            ).tolist()
            self._imu_steps, at = IMU_BLOCK, 0
        self._imu_at = at + 3
        return noise[at], noise[at + 1], noise[at + 2]

    def _disturb(self, dt: float) -> np.ndarray | None:
        """Realism: the tracking error joins the target's velocity; the take-off drift is
        returned for the physics, and the hold point moves with it (not fought)."""
        d = self.disturbance
        if d is None:
            return None
        d.step(dt, self.in_air and self.state.thrust)
        if d.noise.any():
            t = self.target
            t.velocity = d.noise.copy() if t.velocity is None else t.velocity + d.noise
        if d.drift.any():
            self.hold_point[:2] += d.drift[:2] * dt
        return d.drift

    def _failsafes(self, now: float) -> None:
        if self.faults.motor_failed and self.armed:
            self.events.statustext("Motor failure: disarming", mav.MAV_SEVERITY_CRITICAL)
            self.arm(False, "motor failure")
        if not self.armed or self.state.on_ground:
            self.failsafe = False
            return
        if (self.faults.gps_lost or self.battery_low) and self.mode != FlightMode.LAND:
            self.failsafe = True
            cause = "GPS lost" if self.faults.gps_lost else "battery low"
            self.events.statustext(f"Failsafe: {cause}, landing", mav.MAV_SEVERITY_WARNING)
            self.enter(FlightMode.LAND)
            return
        if self._gcs_failsafe(now):
            return
        if self.mode != FlightMode.OFFBOARD:
            return
        timeout = self.persona.offboard_loss_timeout(self.params)
        if timeout is not None and now - self.last_setpoint > timeout:
            fallback = self.persona.offboard_loss_mode(self.params)
            self.events.statustext(
                f"Failsafe: offboard lost, switching to {fallback.value}", mav.MAV_SEVERITY_WARNING
            )
            self.counters["offboard_loss_failsafe"] += 1
            self.enter(fallback)

    def _gcs_failsafe(self, now: float) -> bool:
        """ArduPilot's GCS failsafe (FS_GCS_*): once its GCS was heard, silence longer than
        the timeout switches to the action's mode, once per loss. True when it acted."""
        rule = self.persona.gcs_failsafe(self.params)
        if rule is None or self.gcs_seen_at is None:
            return False
        timeout, fallback = rule
        if now - self.gcs_seen_at <= timeout:
            self.gcs_failsafe = False
            return False
        if self.gcs_failsafe or self.mode in (FlightMode.LAND, fallback):
            return False
        self.gcs_failsafe = True
        self.events.statustext("GCS Failsafe", mav.MAV_SEVERITY_CRITICAL)
        self.counters["gcs_failsafe"] += 1
        self.enter(fallback)
        return True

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
                if self.persona.guided_takeoff:
                    self.mode = FlightMode.OFFBOARD  # still GUIDED, now holding the height
                    self.hold_point = np.array([s.pos[0], s.pos[1], -self.takeoff_alt])
                    self.setpoint = None
                else:
                    self.enter(FlightMode.HOLD)
        elif m == FlightMode.LAND:
            t.position = np.array([self.hold_point[0], self.hold_point[1], s.pos[2]])
            t.velocity = np.array([0.0, 0.0, self.persona.land_speed(self.params)])
        elif m == FlightMode.RTL:
            t = self._rtl_target()
        elif m == FlightMode.OFFBOARD:
            t = self._offboard_target(now)
        self.target = t

    def _rtl_target(self) -> Target:
        s = self.state
        alt = self.persona.rtl_altitude(self.params)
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
            velocity=np.array([0.0, 0.0, self.persona.land_speed(self.params)]),
        )

    def _offboard_target(self, now: float) -> Target:
        sp = self.setpoint
        if sp is None:
            return Target(position=self.hold_point.copy())
        timeout = self.persona.velocity_timeout(self.params)
        if (
            timeout is not None
            and sp.velocity is not None
            and sp.position is None
            and now - self.last_setpoint > timeout
        ):
            # The velocity target is zeroed: the vehicle stops and holds.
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
            if self.armed and self.mode == FlightMode.LAND and self.persona.disarms_on_touchdown:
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
        after_flight = self.mode in (FlightMode.LAND, FlightMode.RTL)
        delay = self.persona.disarm_delay(self.params, after_flight)
        if delay > 0 and now - max(self.ground_since, self.armed_since) >= delay:
            self.arm(False, "auto disarm")
