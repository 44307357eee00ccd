"""The heading to command with a velocity setpoint, shared by both drivers."""

from __future__ import annotations

import math

YAW_MIN_SPEED = 0.5  # m/s: slower than this, the heading is held rather than turned


def yaw_for(mode: str, vn: float, ve: float) -> float | None:
    """The heading (rad) to command: along the horizontal velocity when so configured and
    moving, else None (hold the present heading)."""
    if mode == "velocity" and math.hypot(vn, ve) >= YAW_MIN_SPEED:
        return math.atan2(ve, vn)
    return None
