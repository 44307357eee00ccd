"""The multirotor model: a point mass in 3-D tracking a velocity or position target.

Pure: state in, state out, no I/O and no clock. Local NED metres about the vehicle's home,
z positive down (on the ground z = 0). Velocity tracks its target to first order
(time constant ``tau``) under separate horizontal and vertical acceleration and speed
limits; a position target becomes a velocity target through a proportional gain.
Disarmed or with failed motors the vehicle has no thrust: it falls and stops on the
ground. Battery charge drains with time in the air.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

GRAVITY = 9.81


@dataclass(frozen=True)
class VehicleLimits:
    """A typical small quad."""

    max_speed_xy: float = 12.0
    max_accel_xy: float = 5.0
    max_climb: float = 3.0
    max_descent: float = 1.5
    max_accel_z: float = 3.0
    max_yaw_rate: float = math.radians(90.0)
    tau: float = 0.3  # velocity tracking time constant, s
    position_gain: float = 1.0  # 1/s: velocity per metre of position error
    battery_capacity_s: float = 1500.0  # seconds of hover on a full charge
    noise_pos: float = 0.0  # std of position noise on reports, m
    noise_vel: float = 0.0  # std of velocity noise on reports, m/s


@dataclass
class Target:
    """What the vehicle is asked to do: a velocity, a position, or both (None = unset)."""

    velocity: np.ndarray | None = None  # NED m/s
    position: np.ndarray | None = None  # NED m
    yaw: float | None = None  # rad
    yaw_rate: float | None = None  # rad/s


@dataclass
class VehicleState:
    """Truth of one vehicle."""

    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    yaw_rate: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    thrust: bool = False  # armed and motors working
    battery: float = 1.0  # 0..1
    on_ground: bool = True


def _limit_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v * (limit / n) if n > limit else v


def step(
    state: VehicleState, target: Target, limits: VehicleLimits, dt: float,
    drift: np.ndarray | None = None,
) -> VehicleState:  # fmt: skip
    """Advance ``state`` by ``dt`` seconds toward ``target`` (a new state; input untouched).

    ``drift``: a velocity (NED m/s) the vehicle is carried at, beyond its own, while it has
    thrust and is off the ground; the controller does not see it (take-off wander)."""
    s = VehicleState(
        pos=state.pos.copy(), vel=state.vel.copy(), yaw=state.yaw, yaw_rate=state.yaw_rate,
        roll=state.roll, pitch=state.pitch, thrust=state.thrust, battery=state.battery,
        on_ground=state.on_ground,
    )  # fmt: skip
    if not s.thrust:
        # Free fall until the ground stops it.
        if s.on_ground:
            s.vel[:] = 0.0
        else:
            s.vel[2] += GRAVITY * dt
            s.vel[:2] *= max(0.0, 1.0 - 0.5 * dt)  # drag
        s.yaw_rate = 0.0
    else:
        want = np.zeros(3)
        if target.velocity is not None:
            want = target.velocity.astype(float).copy()
        if target.position is not None:
            want = want + limits.position_gain * (target.position - s.pos)
        want[:2] = _limit_norm(want[:2], limits.max_speed_xy)
        want[2] = min(max(want[2], -limits.max_climb), limits.max_descent)
        dv = (want - s.vel) * min(1.0, dt / limits.tau)
        dv[:2] = _limit_norm(dv[:2], limits.max_accel_xy * dt)
        dv[2] = min(max(dv[2], -limits.max_accel_z * dt), limits.max_accel_z * dt)
        s.vel += dv
        # Tilt that would produce this horizontal acceleration (for ATTITUDE).
        ax, ay = dv[0] / dt, dv[1] / dt
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        fwd, right = c * ax + sn * ay, -sn * ax + c * ay
        s.pitch = -math.atan2(fwd, GRAVITY)
        s.roll = math.atan2(right, GRAVITY)
        s.yaw_rate = _yaw_rate(s.yaw, target, limits)
        s.battery = max(0.0, s.battery - (0.0 if s.on_ground else dt / limits.battery_capacity_s))
    if drift is not None and s.thrust and not s.on_ground:
        s.pos += drift * dt
    s.pos += s.vel * dt
    s.yaw = math.atan2(math.sin(s.yaw + s.yaw_rate * dt), math.cos(s.yaw + s.yaw_rate * dt))
    if s.pos[2] >= 0.0 and s.vel[2] >= 0.0:
        s.pos[2] = 0.0
        s.vel[:] = 0.0
        s.on_ground = True
        s.roll = s.pitch = 0.0
    elif s.pos[2] < -0.05:
        s.on_ground = False
    return s


def _yaw_rate(yaw: float, target: Target, limits: VehicleLimits) -> float:
    if target.yaw is not None:
        err = math.atan2(math.sin(target.yaw - yaw), math.cos(target.yaw - yaw))
        rate = 2.0 * err
    elif target.yaw_rate is not None:
        rate = target.yaw_rate
    else:
        rate = 0.0
    return min(max(rate, -limits.max_yaw_rate), limits.max_yaw_rate)
