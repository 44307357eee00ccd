"""Formation metrics and T* on cases with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_tools.analysis.assignment import bottleneck_distance, bottleneck_time, ring_slots
from swarm_tools.analysis.metrics import (
    algebraic_connectivity,
    first_held,
    ideal_chord,
    order_parameter,
    percentile_summary,
    snapshot,
)
from tests.unit.swarm_views import ring


def test_ideal_ring_scores_perfectly() -> None:
    snap = snapshot(ring(12, 40.0, 0.1) + np.array([5.0, -3.0]), np.array([5.0, -3.0]), 40.0)
    assert snap.radius_rms_m == pytest.approx(0.0, abs=1e-9)
    assert snap.gap_cv == pytest.approx(0.0, abs=1e-9)
    assert snap.min_separation_ratio == pytest.approx(1.0)
    assert snap.centroid_offset_m == pytest.approx(0.0, abs=1e-9)


def test_radius_and_gap_errors() -> None:
    pos = ring(4, 10.0)
    pos[0] *= 1.1
    snap = snapshot(pos, np.zeros(2), 10.0)
    assert snap.radius_max_m == pytest.approx(1.0)
    assert snap.radius_rms_m == pytest.approx(0.5)
    clustered = snapshot(ring(8, 10.0)[:4], np.zeros(2), 10.0)  # gaps 45°, 45°, 45°, 225°
    assert clustered.gap_cv == pytest.approx(np.std([45, 45, 45, 225]) / 90)


def test_connectivity_counts_pairs_at_exactly_the_range() -> None:
    # The paper's ring: Rc equals the diameter, and antipodes sit exactly at Rc.
    pos = ring(24, 150.0)
    assert algebraic_connectivity(pos, 300.0) == pytest.approx(24.0)
    assert algebraic_connectivity(pos, 300.0, tolerance=-1e-9) == pytest.approx(22.0)
    assert algebraic_connectivity(np.array([[0.0, 0.0], [10.0, 0.0]]), 5.0) == 0.0


def test_order_parameter() -> None:
    assert order_parameter(np.tile([1.0, 0.0], (5, 1))) == pytest.approx(1.0)
    assert order_parameter(np.array([[1.0, 0.0], [-1.0, 0.0]])) == pytest.approx(0.0)
    assert order_parameter(np.zeros((3, 2))) == 0.0


def test_first_held_needs_the_whole_dwell() -> None:
    ok = np.array([0, 1, 1, 0, 1, 1, 1, 1], dtype=bool)
    assert first_held(ok, 3) == 4
    assert first_held(ok, 5) is None


def test_bottleneck_assignment_on_known_cases() -> None:
    cost = np.array([[1.0, 9.0], [2.0, 3.0]])
    assert bottleneck_distance(cost) == 3.0  # 0→0 (1), 1→1 (3) beats 0→1 (9)
    slots = ring_slots(np.zeros(2), 100.0, 6, 0.2)
    assert bottleneck_time(slots, np.zeros(2), 100.0, 5.0) == pytest.approx(0.0, abs=0.05)
    shifted = slots + np.array([0.0, 20.0])  # everyone 20 m off: no rotation helps more than that
    # The rotation is searched on a grid, so T* is exact to within its resolution.
    assert bottleneck_time(shifted, np.zeros(2), 100.0, 5.0) <= 20.0 / 5.0 * 1.001
    centre_start = np.zeros((6, 2))  # all at the centre: everyone flies R
    assert bottleneck_time(centre_start, np.zeros(2), 100.0, 5.0) == pytest.approx(20.0)


def test_summary_statistics() -> None:
    s = percentile_summary([1.0, 2.0, 3.0, math.nan])
    assert s["median"] == 2.0 and s["worst"] == 3.0 and s["finite_fraction"] == 0.75
    assert percentile_summary([1.0, 2.0], higher_is_better=True)["worst"] == 1.0
    assert ideal_chord(150.0, 25) == pytest.approx(2 * 150 * math.sin(math.pi / 25))
