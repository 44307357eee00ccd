"""The paper's saturated speed law, its inverse, and the acceleration limit.

Scalar functions of one vector (x, y); ``*_rows`` apply them to every row of an (N, 2)
array. "No limit" is passed as ``inf``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.law.jit import kernel

FloatArray = NDArray[np.float64]

# Largest speed fraction the inverse law is asked for: tan() grows without bound near 1.
MAX_FRACTION = 0.995


@kernel
def saturate(fx: float, fy: float, v_max: float) -> tuple[float, float]:
    """Velocity along the force with speed ``atan(|F|)·2/π·Vmax`` (the paper's law).

    A zero or non-finite force gives zero velocity: the result is always finite and
    never faster than ``v_max``.
    """
    norm = math.hypot(fx, fy)
    if not (math.isfinite(norm) and norm > 0.0):
        return 0.0, 0.0
    scale = math.atan(norm) * (2.0 / math.pi) * v_max / norm
    return fx * scale, fy * scale


@kernel
def force_for_speed(speed: float, v_max: float) -> float:
    """Force magnitude that the speed law maps to ``speed`` (inverse of :func:`saturate`)."""
    fraction = min(max(speed / v_max, 0.0), MAX_FRACTION)
    return math.tan(fraction * (math.pi / 2.0))


@kernel
def clamp_speed(vx: float, vy: float, v_max: float) -> tuple[float, float]:
    """Scale the velocity down to at most ``v_max`` (direction kept)."""
    norm = math.hypot(vx, vy)
    if norm > v_max:
        return vx * v_max / norm, vy * v_max / norm
    return vx, vy


@kernel
def limit_acceleration(
    cx: float, cy: float, vx: float, vy: float, a_max: float, dt: float
) -> tuple[float, float]:
    """Move from the current velocity (vx, vy) toward the command (cx, cy) by at most
    ``a_max·dt``."""
    sx, sy = cx - vx, cy - vy
    norm = math.hypot(sx, sy)
    limit = a_max * dt
    if norm > limit:
        return vx + sx * limit / norm, vy + sy * limit / norm
    return cx, cy


@kernel
def saturate_rows(force: FloatArray, v_max: float) -> FloatArray:
    """:func:`saturate` of every row."""
    out = np.empty_like(force)
    for i in range(force.shape[0]):
        out[i, 0], out[i, 1] = saturate(force[i, 0], force[i, 1], v_max)
    return out


@kernel
def limit_acceleration_rows(
    command: FloatArray, current: FloatArray, a_max: float, dt: float
) -> FloatArray:
    """:func:`limit_acceleration` of every row."""
    out = np.empty_like(command)
    for i in range(command.shape[0]):
        out[i, 0], out[i, 1] = limit_acceleration(
            command[i, 0], command[i, 1], current[i, 0], current[i, 1], a_max, dt
        )
    return out
