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


_SURELY_INSIDE = 1.0 - 1e-9  # x² + y² below limit² × this: the norm is below the limit


def _limit_xy(x: float, y: float, limit: float) -> tuple[float, float]:
    """(x, y) scaled down to norm ``limit`` if longer: numpy's ``hypot`` for the norm when
    it may exceed the limit (``math.hypot`` rounds differently in the last bit), none when
    the squares show it cannot."""
    if x * x + y * y < limit * limit * _SURELY_INSIDE:
        return x, y
    n = float(np.hypot(x, y))
    if n > limit:
        k = limit / n
        return x * k, y * k
    return x, y


def step(
    state: VehicleState, target: Target, limits: VehicleLimits, dt: float,
    drift: np.ndarray | None = None,
) -> VehicleState:  # fmt: skip
    """Advance ``state`` by ``dt`` seconds toward ``target`` (a new state; input untouched).

    ``drift``: a velocity (NED m/s) the vehicle is carried at, beyond its own, while it has
    thrust and is off the ground; the controller does not see it (take-off wander).

    One vehicle's arithmetic on Python floats (numpy's per-call cost dwarfs three elements),
    operation for operation as numpy would do it on the arrays: the same values."""
    px, py, pz = state.pos.tolist()
    vx, vy, vz = state.vel.tolist()
    yaw, yaw_rate, roll, pitch = state.yaw, state.yaw_rate, state.roll, state.pitch
    thrust, battery, on_ground = state.thrust, state.battery, state.on_ground
    if not thrust:
        # Free fall until the ground stops it.
        if on_ground:
            vx = vy = vz = 0.0
        else:
            vz += GRAVITY * dt
            drag = max(0.0, 1.0 - 0.5 * dt)
            vx, vy = vx * drag, vy * drag
        yaw_rate = 0.0
    else:
        wx = wy = wz = 0.0
        if target.velocity is not None:
            ux, uy, uz = target.velocity.tolist()
            wx, wy, wz = float(ux), float(uy), float(uz)
        if target.position is not None:
            tx, ty, tz = target.position.tolist()
            g = limits.position_gain
            wx, wy, wz = wx + g * (tx - px), wy + g * (ty - py), wz + g * (tz - pz)
        wx, wy = _limit_xy(wx, wy, limits.max_speed_xy)
        wz = min(max(wz, -limits.max_climb), limits.max_descent)
        k = min(1.0, dt / limits.tau)
        dx, dy, dz = (wx - vx) * k, (wy - vy) * k, (wz - vz) * k
        dx, dy = _limit_xy(dx, dy, limits.max_accel_xy * dt)
        dz = min(max(dz, -limits.max_accel_z * dt), limits.max_accel_z * dt)
        vx, vy, vz = vx + dx, vy + dy, vz + dz
        # Tilt that would produce this horizontal acceleration (for ATTITUDE).
        ax, ay = dx / dt, dy / dt
        c, sn = math.cos(yaw), math.sin(yaw)
        fwd, right = c * ax + sn * ay, -sn * ax + c * ay
        pitch = -math.atan2(fwd, GRAVITY)
        roll = math.atan2(right, GRAVITY)
        yaw_rate = _yaw_rate(yaw, target, limits)
        battery = max(0.0, battery - (0.0 if on_ground else dt / limits.battery_capacity_s))
    if drift is not None and thrust and not on_ground:
        fx, fy, fz = drift.tolist()
        px, py, pz = px + fx * dt, py + fy * dt, pz + fz * dt
    px, py, pz = px + vx * dt, py + vy * dt, pz + vz * dt
    yaw = math.atan2(math.sin(yaw + yaw_rate * dt), math.cos(yaw + yaw_rate * dt))
    if pz >= 0.0 and vz >= 0.0:
        pz = 0.0
        vx = vy = vz = 0.0
        on_ground = True
        roll = pitch = 0.0
    elif pz < -0.05:
        on_ground = False
    return VehicleState(
        pos=np.array((px, py, pz)), vel=np.array((vx, vy, vz)), yaw=yaw, yaw_rate=yaw_rate,
        roll=roll, pitch=pitch, thrust=thrust, battery=battery, on_ground=on_ground,
    )  # fmt: skip


def _yaw_rate(yaw: float, target: Target, limits: VehicleLimits) -> float:
    if target.yaw is not None:
        err = math.atan2(math.sin(target.yaw - yaw), math.cos(target.yaw - yaw))
        rate = 2.0 * err
    elif target.yaw_rate is not None:
        rate = target.yaw_rate
    else:
        rate = 0.0
    return min(max(rate, -limits.max_yaw_rate), limits.max_yaw_rate)
