"""Each ego's neighbour slots from a spatial index, instead of every vehicle's message.

What a vehicle's step reads of its neighbours: the law only those within Rc (it drops the
rest itself), and progress the one heard furthest along the path (the first by id among
equals) and whether anyone is in transit. So when every receiver holds the same newest
message per sender (:attr:`Network.broadcast`), each ego's slots are the senders a k-d tree
finds within Rc of it, plus the two leaders along the path (the leader's own leader is the
second), in id order as the all-pairs view has them: the step gives the same result, bit
for bit, at O(N·k) instead of O(N²).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from companion.mission.progress import Phase
from companion.mission.vehicle_step import Heard
from swarm_tools.formation_sim.comms import Published

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_SLACK = 1e-9  # the index's distances may round differently: find a hair more, the law filters


def leaders(state: Published, age: FloatArray, fresh: BoolArray, ahead_by: float) -> IntArray:
    """The senders any ego's progress may follow: the first by id of those heard furthest
    along the path, and the first of the next furthest (or the second of the furthest).

    ``ahead_by`` is what progress adds to a message's age (dt − s_lead)."""
    moving = fresh & (state.phase >= Phase.TRANSIT)
    if not moving.any():
        return np.zeros(0, dtype=np.int64)
    heard = np.where(moving, state.s + state.speed * (age + ahead_by), -np.inf)
    top = np.flatnonzero(heard == heard.max())
    if top.size >= 2:
        return top[:2]
    rest = np.where(np.arange(heard.size) == top[0], -np.inf, heard)
    if not np.isfinite(rest.max()):
        return top
    return np.array([top[0], int(np.flatnonzero(rest == rest.max())[0])], dtype=np.int64)


def slots(
    ego_pos: FloatArray, ego_ids: IntArray, at: FloatArray, fresh: BoolArray, reach: float,
    extra: IntArray,
) -> IntArray:  # fmt: skip
    """Per ego (B,), the sender ids (B, K) sorted, −1 padded: fresh senders whose position
    ``at`` (N, 2) lies within ``reach`` of the ego, and ``extra``; never the ego itself."""
    n = at.shape[0]
    ok = np.flatnonzero(fresh & np.isfinite(at).all(axis=1))
    rows = np.zeros(0, dtype=np.int64)
    cols = np.zeros(0, dtype=np.int64)
    finite = np.isfinite(ego_pos).all(axis=1)
    if ok.size and finite.any():
        pairs = cKDTree(ego_pos[finite]).sparse_distance_matrix(
            cKDTree(at[ok]), reach * (1.0 + _SLACK) + _SLACK, output_type="ndarray"
        )
        rows = np.flatnonzero(finite)[pairs["i"].astype(np.int64)]
        cols = ok[pairs["j"].astype(np.int64)]
    B = ego_pos.shape[0]
    rows = np.concatenate([rows, np.repeat(np.arange(B), extra.size)])
    cols = np.concatenate([cols, np.tile(extra, B)])
    key = np.sort(rows * n + cols)
    key = key[np.concatenate([[True], key[1:] != key[:-1]])[: key.size]]  # extras may repeat
    rows, cols = key // n, key % n
    keep = cols != ego_ids[rows]
    rows, cols = rows[keep], cols[keep]
    counts = np.bincount(rows, minlength=B)
    out = np.full((B, int(counts.max()) if B else 0), -1, dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out[rows, np.arange(rows.size) - start[rows]] = cols
    return out


def local_heard(
    state: Published, age: FloatArray, fresh: BoolArray, ego_pos: FloatArray,
    ego_ids: IntArray, reach: float, ahead_by: float, extrapolate: bool,
) -> tuple[Heard, IntArray]:  # fmt: skip
    """The egos' :class:`Heard` over their slots, and the live count each holds (B,)."""
    seen = np.where(fresh, age, 0.0)[:, None]
    at = state.pos + state.vel * seen if extrapolate else state.pos
    at = np.where(fresh[:, None], at, np.nan)
    ids = slots(ego_pos, ego_ids, at, fresh, reach, leaders(state, age, fresh, ahead_by))
    valid = ids >= 0

    def pick(a: NDArray, fill: float) -> NDArray:
        """``a`` at each slot's sender, ``fill`` where the slot is empty (id −1 indexes
        the fill row appended last)."""
        return np.concatenate([a, np.full((1, *a.shape[1:]), fill, dtype=a.dtype)])[ids]

    heard = Heard(
        pos=pick(state.pos, 0.0),
        vel=pick(state.vel, 0.0),
        ids=ids,
        valid=valid,
        age=pick(age, 0.0),
        phase=pick(state.phase, 0),
        s=pick(state.s, 0.0),
        speed=pick(state.speed, 0.0),
        formed=pick(state.formed, False),
        slot=None if state.slot is None else pick(state.slot, np.nan),
    )
    n_live = (int(fresh.sum()) - fresh[ego_ids].astype(np.int64) + 1).astype(np.int64)
    return heard, n_live
