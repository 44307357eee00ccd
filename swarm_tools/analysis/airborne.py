"""Separation in every phase of a recorded flight: 3-D distances between airborne vehicles.

The report's shape metrics start when the swarm starts forming; the climb and the landing
lie outside them. Here every vehicle's latest state (at most ``stale_s`` old) is taken on a
regular grid over the whole recording, and the closest pair of vehicles that are both in
the air (higher than ``airborne_m`` above their start) is found at each instant.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from swarm_tools.fleet.recording import Recording


class ClosestPair(NamedTuple):
    """The closest approach of two airborne vehicles in a recording."""

    distance_m: float  # inf when never two were in the air at once
    t: float  # s, recording time
    pair: tuple[int, int]
    state: str  # the daemon state of the first of them then (e.g. "climb")


def closest_airborne(
    rec: Recording, dt: float = 0.1, stale_s: float = 1.0, airborne_m: float = 0.5
) -> ClosestPair:
    """The closest 3-D approach of two vehicles both in the air, over the whole flight."""
    st = rec.states
    ids = np.unique(st["vehicle"])
    grid = np.arange(float(st["t"].min()), float(st["t"].max()) + 1e-9, dt)
    T, N = len(grid), len(ids)
    pos = np.full((T, N, 3), np.nan)
    state = np.full((T, N), "", dtype=object)
    for j, vid in enumerate(ids):
        rows = np.sort(st[st["vehicle"] == vid], order="t")
        k = np.searchsorted(rows["t"], grid, side="right") - 1
        kk = np.maximum(k, 0)
        fresh = (k >= 0) & (grid - rows["t"][kk] <= stale_s)
        ground = float(rows["down"][0])
        up = ground - rows["down"][kk] > airborne_m
        here = np.c_[rows["north"][kk], rows["east"][kk], rows["down"][kk]]
        pos[:, j] = np.where((fresh & up)[:, None], here, np.nan)
        state[:, j] = rows["state"][kk].astype(str)
    best = ClosestPair(float("inf"), float("nan"), (-1, -1), "")
    for a in range(N):
        d = np.linalg.norm(pos[:, a + 1 :] - pos[:, a : a + 1], axis=2)  # (T, N − a − 1)
        if d.size == 0 or np.isnan(d).all():
            continue
        at, b = (int(i) for i in np.unravel_index(np.nanargmin(d), d.shape))
        if d[at, b] < best.distance_m:
            pair = (int(ids[a]), int(ids[a + 1 + b]))
            best = ClosestPair(float(d[at, b]), float(grid[at]), pair, str(state[at, a]))
    return best
