"""The paper's saturated speed law, its inverse, and the acceleration limit.

All functions are vectorised over a leading batch axis: vectors have shape ``(B, 2)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_TWO_OVER_PI = 2.0 / np.pi
# Largest speed fraction the inverse law is asked for: tan() grows without bound near 1.
_MAX_FRACTION = 0.995


def saturate(force: FloatArray, v_max: float) -> FloatArray:
    """Velocity along ``force`` with speed ``atan(|F|)·2/π·Vmax`` (the paper's law).

    A zero or non-finite force gives zero velocity, so the result is always finite
    and never faster than ``v_max``.
    """
    norm = np.hypot(force[..., 0], force[..., 1])
    ok = np.isfinite(norm) & (norm > 0.0)
    safe_norm = np.where(ok, norm, 1.0)
    scale = np.where(ok, np.arctan(safe_norm) * _TWO_OVER_PI * v_max / safe_norm, 0.0)
    out = np.where(ok[..., None], force, 0.0) * scale[..., None]
    return np.asarray(out, dtype=np.float64)


def force_for_speed(speed: FloatArray | float, v_max: float) -> FloatArray:
    """Force magnitude that the speed law maps to ``speed`` (inverse of :func:`saturate`)."""
    fraction = np.clip(np.asarray(speed, dtype=np.float64) / v_max, 0.0, _MAX_FRACTION)
    return np.asarray(np.tan(fraction * (np.pi / 2.0)), dtype=np.float64)


def clamp_speed(velocity: FloatArray, v_max: float) -> FloatArray:
    """Scale each velocity down to at most ``v_max`` (direction kept)."""
    norm = np.hypot(velocity[..., 0], velocity[..., 1])
    scale = np.where(norm > v_max, v_max / np.maximum(norm, 1e-12), 1.0)
    return np.asarray(velocity * scale[..., None], dtype=np.float64)


def limit_acceleration(
    command: FloatArray, current: FloatArray, a_max: float | None, dt: float
) -> FloatArray:
    """Move from ``current`` toward ``command`` by at most ``a_max·dt`` (no limit if None)."""
    if a_max is None:
        return command
    step = command - current
    norm = np.hypot(step[..., 0], step[..., 1])
    limit = a_max * dt
    scale = np.where(norm > limit, limit / np.maximum(norm, 1e-12), 1.0)
    return np.asarray(current + step * scale[..., None], dtype=np.float64)
