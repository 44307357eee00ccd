"""The distributed law: each force, the formed test, robustness, and re-spacing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.law import DistributedParams, LawState, Neighbours, distributed_step
from companion.law.distributed import neighbour_springs
from companion.law.ring import ring_view
from companion.law.separation import repulsion_force, separation_guard
from tests.unit.swarm_views import ring, swarm_views

P = DistributedParams(radius=100.0, comm_range=1000.0, v_max=5.0, safety_distance=5.0)


def _step(pos: np.ndarray, params: DistributedParams = P, dt: float = 0.1, **kw):
    egos, nbrs, target, state = swarm_views(pos, **kw)
    return distributed_step(egos, nbrs, target, kw.get("state", state), params, dt)


def test_lone_vehicle_flies_straight_to_its_slot_at_near_full_speed() -> None:
    out = _step(np.array([[10.0, 0.0]]))
    v = out.velocity[0]
    np.testing.assert_allclose(out.slot[0], [100.0, 0.0])
    assert v[1] == pytest.approx(0.0, abs=1e-12)
    expected = math.atan(0.9 * P.guidance_gain * 90.0) * 2 / math.pi * P.v_max
    assert v[0] == pytest.approx(expected)


def test_on_an_ideal_ring_the_command_is_the_centre_velocity() -> None:
    pos = ring(8, 100.0, rotation=0.2)
    still = _step(pos)
    np.testing.assert_allclose(still.velocity, 0.0, atol=1e-9)
    moving = _step(pos, centre_vel=(2.0, 0.0))
    np.testing.assert_allclose(moving.velocity, np.tile([2.0, 0.0], (8, 1)), atol=1e-9)


def test_springs_are_zero_at_the_chord_and_pull_or_push_otherwise() -> None:
    chord = 10.0
    ego = np.array([[0.0, 100.0]])
    nbr = np.array([[[-20.0, 100.0], [10.0, 100.0]]])  # pred at 2·chord, succ at the chord
    offsets = nbr - ego[:, None, :]
    dist = np.hypot(offsets[..., 0], offsets[..., 1])
    valid = np.ones((1, 2), dtype=bool)
    view = ring_view(ego, np.array([0]), nbr, np.array([[1, 2]]), valid, np.array([3]))
    attract, repel, dists = neighbour_springs(offsets, dist, view, np.array([chord]), 0.5)
    np.testing.assert_allclose(attract, [[-5.0, 0.0]])  # toward the far one: 0.5·(20 − 10)
    np.testing.assert_allclose(repel, 0.0)
    np.testing.assert_allclose(np.sort(dists[0]), [10.0, 20.0])
    nbr_close = np.array([[[-4.0, 100.0], [10.0, 100.0]]])
    off = nbr_close - ego[:, None, :]
    view = ring_view(ego, np.array([0]), nbr_close, np.array([[1, 2]]), valid, np.array([3]))
    _, repel, _ = neighbour_springs(
        off, np.hypot(off[..., 0], off[..., 1]), view, np.array([chord]), 0.5
    )
    np.testing.assert_allclose(repel, [[3.0, 0.0]])  # away from the near one: 0.5·(10 − 4)


def test_repulsion_points_away_and_grows_as_the_gap_closes() -> None:
    valid = np.ones((1, 1), dtype=bool)
    near = repulsion_force(np.array([[[2.0, 0.0]]]), valid, 5.0, 10.0, 1.0)
    nearer = repulsion_force(np.array([[[1.0, 0.0]]]), valid, 5.0, 10.0, 1.0)
    far = repulsion_force(np.array([[[11.0, 0.0]]]), valid, 5.0, 10.0, 1.0)
    assert near[0, 0] < 0 and nearer[0, 0] < near[0, 0]
    np.testing.assert_allclose(far, 0.0)
    coincident = repulsion_force(np.zeros((1, 1, 2)), valid, 5.0, 10.0, 1.0)
    assert np.isfinite(coincident).all() and np.hypot(*coincident[0]) > 0


def test_guard_limits_the_closing_speed_to_half_the_margin() -> None:
    offsets = np.array([[[8.0, 0.0]]])  # neighbour 8 m ahead, safety 5 m
    v, changed = separation_guard(
        np.array([[5.0, 1.0]]), offsets, np.ones((1, 1), bool), 5.0, None, 1.0, 5.0
    )
    assert changed[0]
    np.testing.assert_allclose(v[0], [3.0 / 2.0, 1.0])  # closing (8 − 5)/(2·dt); sideways kept
    v, changed = separation_guard(
        np.array([[5.0, 0.0]]), offsets, np.ones((1, 1), bool), 5.0, 2.0, 0.1, 5.0
    )
    assert v[0, 0] == pytest.approx(math.sqrt(2.0 * 3.0))  # braking bound with a_max


@pytest.mark.parametrize("a_max", [None, 3.0])
def test_two_vehicles_on_a_collision_course_never_breach_the_safety_distance(a_max) -> None:
    params = DistributedParams(
        radius=50.0, comm_range=500.0, v_max=5.0, a_max=a_max, safety_distance=5.0
    )
    # Their slots are swapped relative to where they start: straight paths would collide.
    pos = np.array([[-30.0, 0.2], [30.0, -0.2]])
    vel = np.array([[5.0, 0.0], [-5.0, 0.0]])
    state = LawState.initial(2)
    dt = 0.1
    closest = np.inf
    for _ in range(600):
        egos, nbrs, target, _s = swarm_views(pos, vel, centre=(0.0, 40.0))
        out = distributed_step(egos, nbrs, target, state, params, dt)
        state = out.state
        vel = out.velocity
        pos = pos + vel * dt
        closest = min(closest, float(np.hypot(*(pos[0] - pos[1]))))
    assert closest >= 5.0 - 1e-9


def test_formed_test_uses_the_whole_view_with_hysteresis() -> None:
    pos = ring(10, 100.0)
    assert _step(pos).state.formed.all()
    bumped = pos.copy()
    bumped[3] *= 1.02  # one vehicle 2 % off the circle: above the 1 % entry tolerance
    fresh = _step(bumped)
    assert not fresh.state.formed.any()  # every vehicle hears it
    egos, nbrs, target, _ = swarm_views(bumped)
    already = LawState(np.zeros(10, np.int8), np.zeros(10, np.int8), np.ones(10, bool))
    kept = distributed_step(egos, nbrs, target, already, P, 0.1)
    assert kept.state.formed.all()  # within the 5× release tolerance


def test_non_finite_inputs_are_ignored_or_give_zero_velocity() -> None:
    pos = ring(5, 100.0)
    egos, nbrs, target, state = swarm_views(pos)
    bad_pos = nbrs.pos.copy()
    bad_pos[0, 1] = [np.nan, 0.0]
    out = distributed_step(
        egos, Neighbours(bad_pos, nbrs.vel, nbrs.ids, nbrs.valid), target, state, P, 0.1
    )
    assert np.isfinite(out.velocity).all()
    assert out.n_used[0] == 3
    egos_bad = type(egos)(np.array([[np.inf, 0.0], *pos[1:]]), egos.vel, egos.ids)
    out = distributed_step(egos_bad, nbrs, target, state, P, 0.1)
    np.testing.assert_array_equal(out.velocity[0], [0.0, 0.0])


def test_neighbours_beyond_the_communication_range_are_not_used() -> None:
    params = DistributedParams(radius=100.0, comm_range=150.0, safety_distance=5.0)
    out = _step(ring(6, 100.0), params)
    # Chords on a ring of 6 with R = 100: 100, 173, 200 → only the two adjacent are in range.
    assert list(out.n_used) == [2] * 6


def _simulate(pos: np.ndarray, heard: np.ndarray, n_live: int, seconds: float) -> np.ndarray:
    params = DistributedParams(radius=100.0, comm_range=1000.0, a_max=3.0, safety_distance=5.0)
    vel = np.zeros_like(pos)
    state = LawState.initial(len(pos))
    dt = 0.1
    for _ in range(round(seconds / dt)):
        egos, nbrs, target, _ = swarm_views(pos, vel, heard=heard, n_live=n_live)
        out = distributed_step(egos, nbrs, target, state, params, dt)
        state, vel = out.state, out.velocity
        pos = pos + vel * dt
    return pos


def test_ring_respaces_when_a_vehicle_leaves() -> None:
    pos = ring(8, 100.0)
    keep = np.arange(8) != 3
    heard = np.ones((7, 7), dtype=bool)
    final = _simulate(pos[keep], heard, 7, 60.0)
    phi = np.sort(np.arctan2(final[:, 1], final[:, 0]))
    gaps = np.diff(np.concatenate([phi, [phi[0] + 2 * np.pi]]))
    assert gaps.std() / (2 * np.pi / 7) < 0.01
    np.testing.assert_allclose(np.hypot(final[:, 0], final[:, 1]), 100.0, atol=0.5)
