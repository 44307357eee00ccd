"""Ring order by bearing around the circle centre, from one vehicle's own view.

The ego sorts the neighbours it has heard by bearing around the centre, counter-clockwise
from itself. Equal bearings are ordered by vehicle id, so every vehicle derives the same
cyclic order from the same data. From that order come its angular predecessor and
successor and a rank for every neighbour, which fixes where each belongs on an evenly
spaced ring (see :func:`ring_rotation`).

When the ego hears fewer vehicles than are alive (an arc of the ring, or a ring whose far
side is out of range), the unheard ones are counted into the gaps they fit (below Rc = 2R,
only gaps where the ring lies out of reach: :func:`far_cosine`), so ranks stay right; a
neighbour across a gap holding unheard vehicles is not the ego's predecessor or
successor.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.law.jit import kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

TWO_PI = 2.0 * math.pi
RELAY_WEIGHT = 16.0  # a relayed slot against a bearing (see ring_rotation)
RELAY_TOLERANCE = 1.0  # spacings a relayed slot may lie from where the ego sees its sender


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
def ranks_with_unheard(
    order: IntArray, ccw: FloatArray, n_live: int, far_cos: float = 2.0
) -> tuple[IntArray, FloatArray, IntArray, BoolArray]:
    """Ranks and certainty (by neighbour index), the view's gaps and unheard count per gap.

    ``gaps[p]`` lies between sorted positions p and p+1 (position 0 is the ego), the last
    closing the circle back to the ego. Vehicles known to be alive but not heard (out of
    range) are placed in the gaps they fit best, one at a time into the gap with the largest
    share per vehicle, and ranks count them: a vehicle ``r`` slots after the ego has rank r.
    A rank is certain when no gap holding unheard vehicles lies between the ego and that
    vehicle on at least one side (on a ring not yet even, the placement can be wrong).

    ``far_cos`` (see :func:`far_cosine`): only gaps reaching a bearing offset from the ego
    whose cosine is below it can hold an unheard vehicle (one on the ring there would be out
    of range), so a ring's near gaps, as wide as its far gap's share, take none by a tie.
    When no gap reaches so far, and by default (2), every gap can.
    """
    m = order.shape[0]
    gaps = np.empty(m + 1)
    host = np.empty(m + 1, dtype=np.bool_)
    prev = 0.0
    for p in range(m + 1):
        a = ccw[order[p]] if p < m else TWO_PI
        gaps[p] = a - prev
        lowest = -1.0 if prev <= math.pi <= a else min(math.cos(prev), math.cos(a))
        host[p] = lowest < far_cos
        prev = a
    room = TWO_PI  # the angle open to unheard vehicles
    if host.all() or not host.any():
        host[:] = True
    else:
        room = 0.0
        for q in range(m + 1):
            if host[q]:
                room += gaps[q]
    unheard = np.zeros(m + 1, dtype=np.int64)
    left = max(n_live - (m + 1), 0)
    # This greedy is D'Hondt's apportionment, which gives every gap at least its lower quota
    # ⌊left·gap/room⌋: one fewer than that surely ends in the gap, so placing those first
    # changes nothing and leaves O(m) to place one by one (a big swarm heard in part).
    if left > m + 1 and room > 0.0:
        for q in range(m + 1):
            if host[q]:
                unheard[q] = max(math.floor(left * gaps[q] / room) - 1, 0)
        left -= unheard.sum()
    for _ in range(left):
        best = 0
        best_share = -1.0
        for q in range(m + 1):
            share = gaps[q] / (1 + unheard[q]) if host[q] else -1.0
            if share > best_share:
                best_share = share
                best = q
        unheard[best] += 1
    rank = np.empty(m, dtype=np.int64)
    certain = np.empty(m, dtype=np.bool_)
    r = 0
    before = 0
    total = unheard.sum()
    for p in range(m):
        r += 1 + unheard[p]
        before += unheard[p]
        rank[order[p]] = r
        certain[order[p]] = before == 0 or before == total
    return rank, gaps, unheard, certain


@kernel
def far_cosine(ego_radius: float, radius: float, reach: float) -> float:
    """The cosine of the bearing offset (about the centre) past which a vehicle on the ring
    of ``radius`` is out of ``reach`` of an ego at ``ego_radius``: for
    :func:`ranks_with_unheard`. 2 (any offset) when the ring fits within reach or the ego
    is at the centre."""
    if reach >= 2.0 * radius or ego_radius <= 0.0:
        return 2.0
    return (radius * radius + ego_radius * ego_radius - reach * reach) / (2.0 * radius * ego_radius)


@kernel
def ring_rotation(
    ego_bearing: float,
    ego_radius: float,
    bearings: FloatArray,
    radii: FloatArray,
    slots: FloatArray,
    rank: IntArray,
    certain: BoolArray,
    n_slots: int,
    radius: float,
) -> float:
    """Bearing of the ego's own slot on an evenly spaced ring of ``n_slots``.

    Every heard vehicle j implies a ring rotation ``bearing_j − 2π·rank_j/n``: where the
    ego's slot is if j sits exactly on its own. The estimate is the circular mean of these,
    each weighted by how well its bearing is defined (``min(1, r_j/R)``: a vehicle at the
    centre has none), over the vehicles whose rank is certain. Vehicles hearing the same
    ring compute mutually consistent slots, so the order is kept and no two vehicles aim for
    one slot.

    ``slots`` (NaN: none) are the slot bearings the neighbours published: each implies the
    rotation ``slot_j − 2π·rank_j/n`` too, with weight ``RELAY_WEIGHT``. Relayed so, a
    rotation spreads over the ring by messages (a consensus, a few ticks across) instead of
    by the vehicles' motion, so vehicles hearing only overlapping arcs agree on one ring.

    A relayed slot is cross-checked against what the ego sees: it is used only when its
    sender is at least half the radius out (its bearing means something) and the slot lies
    within ``RELAY_TOLERANCE`` spacings of that bearing. So one faulty or stale member
    relaying garbage or a wrong constant moves no neighbour's slot by more than a spacing's
    share, and only while it sits near the slot it claims.
    """
    spacing = TWO_PI / n_slots
    w = min(1.0, ego_radius / radius)
    c = w * math.cos(ego_bearing)
    s = w * math.sin(ego_bearing)
    for j in range(bearings.shape[0]):
        if not certain[j]:
            continue
        w = min(1.0, radii[j] / radius)
        implied = bearings[j] - spacing * rank[j]
        c += w * math.cos(implied)
        s += w * math.sin(implied)
        if math.isfinite(slots[j]) and _plausible(slots[j], bearings[j], radii[j], radius, spacing):
            relayed = slots[j] - spacing * rank[j]
            c += RELAY_WEIGHT * math.cos(relayed)
            s += RELAY_WEIGHT * math.sin(relayed)
    if math.hypot(c, s) < 1e-9:
        return ego_bearing
    return math.atan2(s, c)


@kernel
def _plausible(slot: float, bearing: float, r: float, radius: float, spacing: float) -> bool:
    """Whether a relayed slot agrees with its sender's bearing as the ego sees it."""
    if r < 0.5 * radius:
        return False
    off = abs((slot - bearing + math.pi) % TWO_PI - math.pi)
    return off <= RELAY_TOLERANCE * spacing


def wrap_angle(angle: FloatArray | float) -> FloatArray:
    """Angle wrapped into (−π, π]."""
    return np.asarray(np.pi - np.mod(np.pi - np.asarray(angle), TWO_PI), dtype=np.float64)
