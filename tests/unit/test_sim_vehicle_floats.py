"""The vehicle model on Python floats gives numpy's values bit for bit: session 9's step on
arrays (kept here as the reference) and today's, over random states and targets, with and
without thrust, drift, ground contact, and norms at and around the speed and acceleration
limits (where the norm is numpy's ``hypot``)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from sim_bridge.vehicle import GRAVITY, Target, VehicleLimits, VehicleState, _yaw_rate, step


def _limit_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v * (limit / n) if n > limit else v


def _numpy_step(
    state: VehicleState, target: Target, limits: VehicleLimits, dt: float,
    drift: np.ndarray | None = None,
) -> VehicleState:  # fmt: skip
    """The step before it moved to floats (session 9), verbatim."""
    s = VehicleState(
        pos=state.pos.copy(), vel=state.vel.copy(), yaw=state.yaw, yaw_rate=state.yaw_rate,
        roll=state.roll, pitch=state.pitch, thrust=state.thrust, battery=state.battery,
        on_ground=state.on_ground,
    )  # fmt: skip
    if not s.thrust:
        if s.on_ground:
            s.vel[:] = 0.0
        else:
            s.vel[2] += GRAVITY * dt
            s.vel[:2] *= max(0.0, 1.0 - 0.5 * dt)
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


def _bits(s: VehicleState) -> tuple[object, ...]:
    """Every field, floats as their 8 bytes (so -0.0 and 0.0 differ)."""
    f = struct.Struct("<d").pack
    return (
        s.pos.dtype, s.pos.tobytes(), s.vel.dtype, s.vel.tobytes(), f(s.yaw), f(s.yaw_rate),
        f(s.roll), f(s.pitch), s.thrust, f(s.battery), s.on_ground,
    )  # fmt: skip


def _vec(rng: np.random.Generator, scale: float) -> np.ndarray:
    kind = rng.integers(5)
    if kind == 0:
        return np.zeros(3)
    if kind == 1:  # signed zeros and exact values
        return np.array([-0.0, 0.0, -0.0]) + rng.integers(-3, 4, 3) * 0.0
    return rng.normal(0.0, scale, 3)


def _on_the_limit(rng: np.random.Generator, limit: float) -> np.ndarray:
    """A horizontal vector whose norm is the limit, to within a few ulps either way."""
    a = rng.uniform(0.0, 2 * math.pi)
    n = limit * (1.0 + rng.integers(-4, 5) * 2.0**-52)
    return np.array([n * math.cos(a), n * math.sin(a), rng.normal()])


@pytest.mark.parametrize("seed", range(4))
def test_float_step_gives_the_numpy_step_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lim = VehicleLimits(noise_pos=0.1)
    dt = 0.02
    for k in range(3000):
        pos = _vec(rng, 20.0)
        pos[2] = -abs(pos[2]) if rng.random() < 0.8 else abs(pos[2])
        state = VehicleState(
            pos=pos, vel=_vec(rng, 4.0), yaw=float(rng.uniform(-4, 4)),
            yaw_rate=float(rng.normal()), roll=float(rng.normal(0, 0.2)),
            pitch=float(rng.normal(0, 0.2)), thrust=bool(rng.random() < 0.8),
            battery=float(rng.uniform(0, 1)), on_ground=bool(rng.random() < 0.3),
        )  # fmt: skip
        target = Target()
        if rng.random() < 0.6:
            target.velocity = _vec(rng, 8.0)
            if k % 7 == 0:
                target.velocity = _on_the_limit(rng, lim.max_speed_xy)
            if k % 11 == 0:
                target.velocity = rng.integers(-20, 20, 3)  # an integer array
        if rng.random() < 0.6:
            target.position = pos + _vec(rng, 15.0)
        if k % 13 == 0:  # the acceleration limit, exactly: dv is want − vel scaled
            state.vel = np.zeros(3)
            target.velocity = _on_the_limit(rng, lim.max_accel_xy * dt / min(1.0, dt / lim.tau))
            target.position = None
        if rng.random() < 0.3:
            target.yaw = float(rng.uniform(-4, 4))
        elif rng.random() < 0.3:
            target.yaw_rate = float(rng.normal(0, 3))
        drift = None if rng.random() < 0.5 else rng.normal(0, 0.5, 3)
        want = _numpy_step(state, target, lim, dt, drift)
        got = step(state, target, lim, dt, drift)
        assert _bits(got) == _bits(want), (k, state, target, drift)


def test_a_long_flight_stays_bit_for_bit() -> None:
    """Fed back into itself (as the flight does) for 60 simulated seconds."""
    lim, dt = VehicleLimits(), 0.02
    a = b = VehicleState(thrust=True)
    rng = np.random.default_rng(9)
    for k in range(3000):
        if k % 250 == 0:
            target = Target(
                velocity=rng.normal(0, 6, 3) if k % 500 else None,
                position=rng.normal(0, 30, 3) - [0, 0, 20] if k % 750 else None,
                yaw=float(rng.uniform(-3, 3)),
            )  # fmt: skip
        drift = np.array([0.3, -0.2, 0.0]) if 500 < k < 1500 else None
        a = _numpy_step(a, target, lim, dt, drift)
        b = step(b, target, lim, dt, drift)
        assert _bits(a) == _bits(b), k
    assert not a.on_ground
