"""Bearing order around the centre, ties, ranks, and partial views."""

from __future__ import annotations

import numpy as np

from companion.law.ring import ring_rotation, ring_view, wrap_angle
from tests.unit.swarm_views import ring


def _view(ego: np.ndarray, ego_id: int, nbrs: np.ndarray, ids: list[int], n_live: int):
    valid = np.ones((1, len(nbrs)), dtype=bool)
    return ring_view(
        ego[None], np.array([ego_id]), nbrs[None], np.array([ids]), valid, np.array([n_live])
    ), valid


def test_predecessor_and_successor_by_bearing_not_index() -> None:
    ego = np.array([10.0, 0.0])  # bearing 0
    nbrs = np.array([[0.0, 10.0], [0.0, -10.0], [-10.0, 0.0]])  # 90°, −90°, 180°
    view, _ = _view(ego, 5, nbrs, [1, 2, 3], 4)
    assert view.succ[0] == 0  # counter-clockwise next: the one at 90°
    assert view.pred[0] == 1  # the one at −90°
    assert list(view.rank[0]) == [1, 3, 2]
    assert view.has_pred[0] and view.has_succ[0]


def test_equal_bearings_are_ordered_by_id() -> None:
    ego = np.array([10.0, 0.0])
    # Two neighbours on the ego's own bearing, farther out: the lower id sorts before the
    # ego (it is the predecessor), the higher id right after it (the successor).
    nbrs = np.array([[20.0, 0.0], [30.0, 0.0], [0.0, 10.0]])
    view, _ = _view(ego, 5, nbrs, [3, 8, 9], 4)
    assert view.pred[0] == 0  # id 3
    assert view.succ[0] == 1  # id 8
    # Every vehicle derives the same cyclic order: from id 8's view, id 5 precedes it.
    view8, _ = _view(nbrs[1], 8, np.array([ego, nbrs[0], nbrs[2]]), [5, 3, 9], 4)
    assert view8.pred[0] == 0


def test_vehicle_at_the_centre_gets_a_finite_order() -> None:
    view, valid = _view(np.zeros(2), 0, np.array([[5.0, 0.0], [0.0, 5.0]]), [1, 2], 3)
    slot = ring_rotation(view, valid, np.array([3]), 5.0)
    assert np.isfinite(slot).all()


def test_partial_view_has_no_neighbour_across_the_open_side() -> None:
    # The ego hears only vehicles counter-clockwise of it, on a ring of 12.
    pos = ring(12, 100.0)
    view, _ = _view(pos[0], 0, pos[1:4], [1, 2, 3], 12)
    assert view.has_succ[0] and not view.has_pred[0]
    assert list(view.rank[0]) == [1, 2, 3]


def test_full_ring_rotation_puts_each_vehicle_on_its_own_bearing() -> None:
    pos = ring(8, 50.0, rotation=0.3)
    for i in range(8):
        others = np.delete(pos, i, axis=0)
        view, valid = _view(pos[i], i, others, [j for j in range(8) if j != i], 8)
        slot = ring_rotation(view, valid, np.array([8]), 50.0)
        assert abs(wrap_angle(slot - np.arctan2(pos[i, 1], pos[i, 0]))[0]) < 1e-12


def test_slots_are_distinct_and_order_preserving_from_a_cluster() -> None:
    rng = np.random.default_rng(3)
    pos = rng.random((10, 2)) * 30 + 5  # all in one quadrant
    slots = []
    for i in range(10):
        others = np.delete(pos, i, axis=0)
        view, valid = _view(pos[i], i, others, [j for j in range(10) if j != i], 10)
        slots.append(ring_rotation(view, valid, np.array([10]), 100.0)[0])
    order_now = np.argsort(np.arctan2(pos[:, 1], pos[:, 0]))
    gaps = np.diff(np.unwrap(np.array(slots)[order_now]))
    np.testing.assert_allclose(np.mod(gaps, 2 * np.pi), 2 * np.pi / 10, atol=1e-9)
