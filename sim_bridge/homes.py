"""Home positions of a fleet: north/east offsets (m) from the shared origin."""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.config import Homes


def home_offsets(homes: Homes, n: int) -> list[tuple[float, float]]:
    """Offsets for ``n`` vehicles in the configured layout."""
    if homes.layout == "grid":
        cols = math.ceil(math.sqrt(n))
        return [((i // cols) * homes.spacing, (i % cols) * homes.spacing) for i in range(n)]
    if homes.layout == "circle":
        return [
            (
                homes.radius * math.cos(2 * math.pi * i / n),
                homes.radius * math.sin(2 * math.pi * i / n),
            )
            for i in range(n)
        ]
    rng = np.random.default_rng(homes.seed)
    pts: list[tuple[float, float]] = []
    for _ in range(500 * n + 1000):
        p = (float(rng.random() * homes.size), float(rng.random() * homes.size))
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) >= homes.min_spacing for q in pts):
            pts.append(p)
            if len(pts) == n:
                return pts
    raise ValueError(f"cannot place {n} homes {homes.min_spacing} m apart in a {homes.size} m box")
