"""T*: the bottleneck assignment time of a start (issue 2 §5).

Over rotations of the ideal ring, the smallest possible largest straight-line distance any
vehicle must fly to a distinct slot, divided by Vmax. For a fixed rotation this is the
bottleneck assignment problem, solved exactly by bisection over the sorted distances with
a bipartite perfect-matching test; the rotation is searched on a grid over one slot
spacing and refined around the best grid point.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

FloatArray = NDArray[np.float64]


def ring_slots(centre: FloatArray, radius: float, n: int, rotation: float) -> FloatArray:
    """Slot positions (n, 2) of the ideal ring at ``rotation`` radians."""
    ang = rotation + 2 * np.pi * np.arange(n) / n
    return np.asarray(centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1))


def bottleneck_distance(cost: FloatArray) -> float:
    """Smallest threshold t such that a perfect matching exists using costs ≤ t."""
    values = np.unique(cost)
    lo, hi = 0, len(values) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        match = maximum_bipartite_matching(csr_matrix(cost <= values[mid]), perm_type="column")
        if (match >= 0).all():
            hi = mid
        else:
            lo = mid + 1
    return float(values[lo])


def _at_rotation(pos: FloatArray, centre: FloatArray, radius: float, rotation: float) -> float:
    slots = ring_slots(centre, radius, len(pos), rotation)
    d = pos[:, None, :] - slots[None, :, :]
    return bottleneck_distance(np.hypot(d[..., 0], d[..., 1]))


def bottleneck_time(
    pos: FloatArray, centre: FloatArray, radius: float, v_max: float, grid: int = 72
) -> float:
    """T* in seconds for vehicles at ``pos`` forming an ideal ring of ``radius``."""
    n = len(pos)
    period = 2 * np.pi / n
    rotations = np.linspace(0.0, period, grid, endpoint=False)
    costs = np.array([_at_rotation(pos, centre, radius, r) for r in rotations])
    best = int(np.argmin(costs))
    step = period / grid
    fine = rotations[best] + np.linspace(-step, step, 9)
    best_cost = min(float(costs[best]), *(_at_rotation(pos, centre, radius, r) for r in fine))
    return best_cost / v_max
