"""Ring order by bearing around the circle centre, from one vehicle's own view.

Each ego vehicle sorts the neighbours it has heard by bearing around the centre, counter-
clockwise from itself. Ties in bearing are broken by vehicle id, so every vehicle derives
the same cyclic order from the same data. From that order it takes its angular predecessor
and successor, and a relative rank for every neighbour, which fixes where each one belongs
on an evenly spaced ring (see :func:`ring_rotation`).

Vectorised over a batch of egos: ego arrays have shape ``(B, …)``, neighbour arrays
``(B, K, …)`` with a validity mask ``(B, K)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class RingView:
    """One ego's ring order.

    ``rank[b, k]`` is neighbour k's signed position relative to the ego (ego = 0, +1 its
    successor counter-clockwise, −1 its predecessor); 0 where invalid. ``pred``/``succ`` are
    neighbour indices, valid where ``has_pred``/``has_succ``.
    """

    ego_bearing: FloatArray  # (B,)
    ego_radius: FloatArray  # (B,)
    bearing: FloatArray  # (B, K)
    radius: FloatArray  # (B, K)
    rank: IntArray  # (B, K)
    n_view: IntArray  # (B,) ego plus valid neighbours
    pred: IntArray  # (B,)
    succ: IntArray  # (B,)
    has_pred: BoolArray  # (B,)
    has_succ: BoolArray  # (B,)
    gaps: FloatArray  # (B, K+1) angular gaps between consecutive vehicles of the view
    gap_used: BoolArray  # (B, K+1) gaps between two vehicles (not the open side of an arc)


def ring_view(
    ego_rel: FloatArray,
    ego_id: IntArray,
    nbr_rel: FloatArray,
    nbr_id: IntArray,
    valid: BoolArray,
    n_live: IntArray,
) -> RingView:
    """Order the valid neighbours by bearing around the centre, relative to the ego.

    ``ego_rel`` and ``nbr_rel`` are positions relative to the circle centre. ``n_live`` is
    the number of live vehicles the ego knows of; when its view holds fewer (it hears only
    an arc of the ring) the ranks are counted outward from the ego on both sides of the
    largest empty gap, and the vehicles at the ends of the arc have no predecessor or
    successor across that gap.
    """
    B, K = valid.shape
    ego_bearing = np.arctan2(ego_rel[:, 1], ego_rel[:, 0])
    ego_radius = np.hypot(ego_rel[:, 0], ego_rel[:, 1])
    bearing = np.arctan2(nbr_rel[..., 1], nbr_rel[..., 0])
    radius = np.hypot(nbr_rel[..., 0], nbr_rel[..., 1])

    # Counter-clockwise angle from the ego, in [0, 2π); an equal bearing with a lower id
    # sorts just before the ego (at 2π), with a higher id just after it.
    ccw = np.mod(bearing - ego_bearing[:, None], TWO_PI)
    ccw = np.where((ccw == 0.0) & (nbr_id < ego_id[:, None]), TWO_PI, ccw)
    key = np.where(valid, ccw, np.inf)
    # Ids break remaining ties deterministically (lexsort: last key is primary).
    order = np.lexsort((nbr_id, key), axis=-1)
    sorted_key = np.take_along_axis(key, order, axis=1)
    n_valid = valid.sum(axis=1)
    n_view = n_valid + 1

    # Gaps between consecutive vehicles, ego first: seq = [0, sorted valid..., 2π].
    seq = np.concatenate(
        [np.zeros((B, 1)), np.minimum(sorted_key, TWO_PI), np.full((B, 1), TWO_PI)], axis=1
    )
    gaps = np.diff(seq, axis=1)  # (B, K+1); gaps past the last valid one are 0
    partial = n_view < n_live
    largest = np.argmax(gaps, axis=1)  # gap j lies between sorted position j and j+1
    # Sorted positions (1-based) past the largest gap count backward from the ego when the
    # view is partial; on a full ring both counts give the same slot modulo 2π.
    pos = np.broadcast_to(np.arange(1, K + 1), (B, K))
    split = np.where(partial, largest, n_valid)[:, None]
    sorted_rank = np.where(pos > split, pos - n_view[:, None], pos)
    rank = np.zeros((B, K), dtype=np.int64)
    np.put_along_axis(rank, order, sorted_rank, axis=1)
    rank = np.where(valid, rank, 0)

    rows = np.arange(B)
    succ = order[:, 0]
    pred = order[rows, np.maximum(n_valid - 1, 0)]
    has_any = n_valid > 0
    has_succ = has_any & ~(partial & (largest == 0))
    has_pred = has_any & ~(partial & (largest == n_valid))
    gap_index = np.arange(K + 1)
    gap_used = (gap_index[None, :] <= n_valid[:, None]) & has_any[:, None]
    gap_used &= ~(partial[:, None] & (gap_index[None, :] == largest[:, None]))
    return RingView(
        ego_bearing=ego_bearing,
        ego_radius=ego_radius,
        bearing=bearing,
        radius=radius,
        rank=rank,
        n_view=n_view.astype(np.int64),
        pred=pred.astype(np.int64),
        succ=succ.astype(np.int64),
        has_pred=has_pred,
        has_succ=has_succ,
        gaps=gaps,
        gap_used=gap_used,
    )


def ring_rotation(view: RingView, valid: BoolArray, n_slots: IntArray, radius: float) -> FloatArray:
    """Bearing of the ego's own slot on an evenly spaced ring of ``n_slots`` slots.

    Every heard vehicle j implies a ring rotation ``bearing_j − 2π·rank_j/n``: where slot 0
    (the ego's) would be if j sat exactly on its slot. The estimate is the circular mean of
    these, each weighted by how well its bearing is defined (``min(1, r_j/R)``: a vehicle
    at the centre has no bearing). Vehicles that hear the same ring compute mutually
    consistent slots, so the order is kept and no two vehicles aim for one slot.
    """
    spacing = TWO_PI / n_slots.astype(np.float64)
    w_ego = np.minimum(1.0, view.ego_radius / radius)
    w_nbr = np.where(valid, np.minimum(1.0, view.radius / radius), 0.0)
    implied = view.bearing - spacing[:, None] * view.rank
    c = w_ego * np.cos(view.ego_bearing) + (w_nbr * np.cos(implied)).sum(axis=1)
    s = w_ego * np.sin(view.ego_bearing) + (w_nbr * np.sin(implied)).sum(axis=1)
    degenerate = np.hypot(c, s) < 1e-9
    return np.asarray(np.where(degenerate, view.ego_bearing, np.arctan2(s, c)), dtype=np.float64)


def wrap_angle(angle: FloatArray) -> FloatArray:
    """Angle wrapped into (−π, π]."""
    return np.asarray(np.pi - np.mod(np.pi - angle, TWO_PI), dtype=np.float64)
