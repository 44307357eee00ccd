"""Bearing order around the centre, ties, slots, and partial views (through the law)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.law import DistributedParams, distributed_step
from companion.law.ring import (
    counter_clockwise_order,
    far_cosine,
    ranks_with_unheard,
    ring_rotation,
    wrap_angle,
)
from tests.unit.swarm_views import ring, swarm_views

P = DistributedParams(radius=100.0, comm_range=1e4, safety_distance=1.0)


def _law(pos: np.ndarray, **kw):
    egos, nbrs, target, state = swarm_views(pos, **kw)
    return distributed_step(egos, nbrs, target, state, P, 0.1)


def test_predecessor_and_successor_by_bearing_not_index() -> None:
    pos = np.array([[10.0, 0.0], [0.0, 10.0], [0.0, -10.0], [-10.0, 0.0]])  # 0°, 90°, −90°, 180°
    out = _law(pos)
    assert out.succ_id[0] == 1 and out.pred_id[0] == 2
    assert out.succ_id[3] == 2 and out.pred_id[3] == 1


def test_equal_bearings_are_ordered_by_id() -> None:
    # Vehicles 0, 1, 2 on one bearing: the cyclic order is 0 → 1 → 2 (by id), then 3.
    pos = np.array([[10.0, 0.0], [20.0, 0.0], [30.0, 0.0], [0.0, 10.0]])
    out = _law(pos)
    assert list(out.succ_id) == [1, 2, 3, 0]
    assert list(out.pred_id) == [3, 0, 1, 2]


def test_unheard_vehicles_are_counted_into_the_gaps_they_fit() -> None:
    order, ccw = counter_clockwise_order(0.0, 0, np.array([0.5, 1.0, -0.5]), np.array([1, 2, 3]))
    assert list(order) == [0, 1, 2]  # 0.5, 1.0, then −0.5 ≡ 2π − 0.5
    rank, gaps, unheard, certain = ranks_with_unheard(order, ccw, 12)
    assert certain.all()
    assert list(unheard) == [0, 0, 8, 0]  # all 8 unheard in the gap from 1.0 round to −0.5
    assert list(rank) == [1, 2, 11]  # rank 11 of 12 ≡ the ego's predecessor
    rank_full, _, unheard_full, _ = ranks_with_unheard(order, ccw, 4)
    assert unheard_full.sum() == 0 and list(rank_full) == [1, 2, 3]
    np.testing.assert_allclose(gaps.sum(), 2 * np.pi)


def test_scattered_unheard_vehicles_keep_the_ranks_right() -> None:
    # A ring of 12 seen from vehicle 0, with vehicles 5 and 7 (its far side) unheard.
    bearings = 2 * np.pi * np.arange(12) / 12
    heard = [j for j in range(1, 12) if j not in (5, 7)]
    order, ccw = counter_clockwise_order(0.0, 0, bearings[heard], np.array(heard))
    rank, _, unheard, certain = ranks_with_unheard(order, ccw, 12)
    assert list(rank) == heard
    assert unheard.sum() == 2
    # Vehicle 6 lies between the two unheard ones: its rank rests on where they were put.
    assert list(certain) == [j != 6 for j in heard]


def test_far_cosine_is_the_bearing_offset_where_the_ring_leaves_reach() -> None:
    assert far_cosine(100.0, 100.0, 100.0) == pytest.approx(0.5)  # Rc = R: 60° each side
    assert far_cosine(100.0, 100.0, 200.0) == 2.0  # the whole ring within reach
    assert far_cosine(0.0, 100.0, 50.0) == 2.0  # at the centre: no bearing to go by
    assert far_cosine(100.0, 100.0, 60.0) == pytest.approx(0.82)  # Rc = 0.6R: ±34.9°


def test_unheard_vehicles_go_only_where_the_ring_is_out_of_reach() -> None:
    # A ring of 25 heard at Rc = R from vehicle 0: vehicles 1-4 and 21-24 heard, 16 unheard.
    # Vehicle 2 sits 1° late, so the gap 1 → 2 is wider than the far gap's share per
    # vehicle: counted by width alone, one unheard vehicle lands in it, vehicles 2-4 rank
    # one too high and lose their certainty. Out of reach is only the far side.
    spacing = 2 * np.pi / 25
    heard = [1, 2, 3, 4, 21, 22, 23, 24]
    bearings = spacing * np.array(heard, dtype=float)
    bearings[1] += np.radians(1.0)
    order, ccw = counter_clockwise_order(0.0, 0, bearings, np.array(heard))
    rank, _, unheard, certain = ranks_with_unheard(order, ccw, 25)
    assert unheard[1] == 1 and not certain[1:4].any()  # by width alone
    rank, _, unheard, certain = ranks_with_unheard(order, ccw, 25, far_cosine(1.0, 1.0, 1.0))
    assert list(unheard) == [0, 0, 0, 0, 16, 0, 0, 0, 0]
    assert list(rank) == heard and certain.all()


def test_vehicle_at_the_centre_gets_a_finite_slot() -> None:
    out = _law(np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]]))
    assert np.isfinite(out.slot).all() and np.isfinite(out.velocity).all()


def test_partial_view_has_no_neighbour_across_the_open_side() -> None:
    pos = ring(12, 100.0)[:4]  # vehicles 0..3 of a ring of 12, hearing only each other
    out = _law(pos, n_live=12)
    assert out.pred_id[0] == -1 and out.succ_id[0] == 1
    assert out.pred_id[3] == 2 and out.succ_id[3] == -1


def test_full_ring_slots_are_the_vehicles_own_positions() -> None:
    pos = ring(8, 100.0, rotation=0.3)
    out = _law(pos)
    np.testing.assert_allclose(out.slot, pos, atol=1e-9)


def test_slots_from_a_cluster_are_distinct_evenly_spaced_and_keep_the_order() -> None:
    rng = np.random.default_rng(3)
    pos = rng.random((10, 2)) * 30 + 5  # all in one quadrant
    out = _law(pos)
    order = np.argsort(np.arctan2(pos[:, 1], pos[:, 0]))
    slot_bearing = np.arctan2(out.slot[:, 1], out.slot[:, 0])[order]
    gaps = np.mod(np.diff(slot_bearing), 2 * np.pi)
    np.testing.assert_allclose(gaps, 2 * np.pi / 10, atol=1e-9)
    np.testing.assert_allclose(np.hypot(out.slot[:, 0], out.slot[:, 1]), 100.0)


def test_wrap_angle() -> None:
    np.testing.assert_allclose(
        wrap_angle(np.array([3 * np.pi, -np.pi / 2, 0.0])), [np.pi, -np.pi / 2, 0.0]
    )


def _arc_rotation(slots: np.ndarray) -> float:
    """The ego at 0 rad hears two vehicles at 0.2 and 0.4 rad (ranks 1, 2, certain) of a
    ring of 10 slots (spacing 0.628 rad): its slot from their bearings and ``slots``."""
    bearings = np.array([0.2, 0.4])
    return ring_rotation(
        0.0, 100.0, bearings, np.full(2, 100.0), slots, np.array([1, 2]),
        np.ones(2, dtype=bool), 10, 100.0,
    )  # fmt: skip


def test_without_relayed_slots_the_rotation_comes_from_bearings() -> None:
    spacing = 2 * np.pi / 10
    expected = np.angle(1 + np.exp(1j * (0.2 - spacing)) + np.exp(1j * (0.4 - 2 * spacing)))
    assert _arc_rotation(np.full(2, np.nan)) == pytest.approx(expected)


def test_relayed_slots_pull_the_slot_to_the_ring_they_agree_on() -> None:
    # Both neighbours' slots put the ego's slot at −1.0 rad: the relayed slots dominate.
    spacing = 2 * np.pi / 10
    slots = np.array([-1.0 + spacing, -1.0 + 2 * spacing])
    without = _arc_rotation(np.full(2, np.nan))
    got = _arc_rotation(slots)
    assert abs(got - (-1.0)) < 0.1 < abs(without - (-1.0))
