"""Ring order by bearing around the circle centre, from one vehicle's own view.

The ego sorts the neighbours it has heard by bearing around the centre, counter-clockwise
from itself. Equal bearings are ordered by vehicle id, so every vehicle derives the same
cyclic order from the same data. From that order come its angular predecessor and
successor and a signed rank for every neighbour, which fixes where each belongs on an
evenly spaced ring (see :func:`ring_rotation`).

When the ego hears fewer vehicles than are alive (only an arc of the ring), ranks count
outward from the ego on both sides of the largest empty gap, and the vehicles at the ends
of the arc have no neighbour across that gap. On a full ring both ways of counting give
the same slot modulo 2π.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.law.jit import kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

TWO_PI = 2.0 * math.pi


@kernel
def counter_clockwise_order(
    ego_bearing: float, ego_id: int, bearings: FloatArray, ids: IntArray
) -> tuple[IntArray, FloatArray]:
    """Neighbour indices sorted counter-clockwise from the ego, and each one's angle from it.

    Angles are in (0, 2π]: one at the ego's own bearing sorts just after it if its id is
    higher, just before it (at 2π) if lower; remaining ties go by id.
    """
    m = bearings.shape[0]
    ccw = np.empty(m)
    for j in range(m):
        c = (bearings[j] - ego_bearing) % TWO_PI
        if c == 0.0 and ids[j] < ego_id:
            c = TWO_PI
        ccw[j] = c
    order = np.argsort(ccw, kind="mergesort")
    # Order runs of equal angles by id (insertion sort: such runs are tiny).
    for p in range(1, m):
        q = p
        while q > 0 and ccw[order[q]] == ccw[order[q - 1]] and ids[order[q]] < ids[order[q - 1]]:
            order[q], order[q - 1] = order[q - 1], order[q]
            q -= 1
    return order, ccw


@kernel
def signed_ranks(
    order: IntArray, ccw: FloatArray, n_live: int
) -> tuple[IntArray, FloatArray, int, bool]:
    """Ranks (by neighbour index), the gaps of the view, the largest gap's index, partial.

    ``gaps[p]`` lies between sorted positions p and p+1 (position 0 is the ego), the last
    one closing the circle back to the ego.
    """
    m = order.shape[0]
    n_view = m + 1
    partial = n_view < n_live
    gaps = np.empty(m + 1)
    prev = 0.0
    for p in range(m):
        a = ccw[order[p]]
        gaps[p] = a - prev
        prev = a
    gaps[m] = TWO_PI - prev
    largest = int(np.argmax(gaps))
    rank = np.empty(m, dtype=np.int64)
    for p in range(m):
        pos = p + 1
        rank[order[p]] = pos - n_view if (partial and pos > largest) else pos
    return rank, gaps, largest, partial


@kernel
def ring_rotation(
    ego_bearing: float,
    ego_radius: float,
    bearings: FloatArray,
    radii: FloatArray,
    rank: IntArray,
    n_slots: int,
    radius: float,
) -> float:
    """Bearing of the ego's own slot on an evenly spaced ring of ``n_slots``.

    Every heard vehicle j implies a ring rotation ``bearing_j − 2π·rank_j/n``: where the
    ego's slot is if j sits exactly on its own. The estimate is the circular mean of these,
    each weighted by how well its bearing is defined (``min(1, r_j/R)``: a vehicle at the
    centre has none). Vehicles hearing the same ring compute mutually consistent slots, so
    the order is kept and no two vehicles aim for one slot.
    """
    spacing = TWO_PI / n_slots
    w = min(1.0, ego_radius / radius)
    c = w * math.cos(ego_bearing)
    s = w * math.sin(ego_bearing)
    for j in range(bearings.shape[0]):
        w = min(1.0, radii[j] / radius)
        implied = bearings[j] - spacing * rank[j]
        c += w * math.cos(implied)
        s += w * math.sin(implied)
    if math.hypot(c, s) < 1e-9:
        return ego_bearing
    return math.atan2(s, c)


def wrap_angle(angle: FloatArray | float) -> FloatArray:
    """Angle wrapped into (−π, π]."""
    return np.asarray(np.pi - np.mod(np.pi - np.asarray(angle), TWO_PI), dtype=np.float64)
