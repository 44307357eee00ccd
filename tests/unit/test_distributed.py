"""The distributed law: each force, the formed test, robustness, and re-spacing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.law import DistributedParams, LawState, Neighbours, distributed_step
from companion.law.distributed import spring_force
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
    assert spring_force(10.0, 0.0, 10.0, 0.5) == (0.0, 0.0, 0.0)
    fx, fy, stretch = spring_force(-20.0, 0.0, 10.0, 0.5)  # twice the chord away: pull
    assert (fx, fy, stretch) == pytest.approx((-5.0, 0.0, 5.0))
    fx, fy, stretch = spring_force(4.0, 0.0, 10.0, 0.5)  # too close: push away
    assert (fx, fy, stretch) == pytest.approx((-3.0, 0.0, -3.0))


def test_repulsion_points_away_and_grows_as_the_gap_closes() -> None:
    slot = np.array([0])
    near = repulsion_force(np.array([[2.0, 0.0]]), slot, 5.0, 10.0, 1.0)
    nearer = repulsion_force(np.array([[1.0, 0.0]]), slot, 5.0, 10.0, 1.0)
    far = repulsion_force(np.array([[11.0, 0.0]]), slot, 5.0, 10.0, 1.0)
    assert near[0] < 0 and nearer[0] < near[0]
    assert near[0] == pytest.approx(-(10.0 / 2.0 - 1.0))
    assert far == (0.0, 0.0)
    coincident = repulsion_force(np.zeros((1, 2)), slot, 5.0, 10.0, 1.0)
    assert np.isfinite(coincident).all() and np.hypot(*coincident) > 0


def test_guard_limits_the_closing_speed_to_half_the_margin() -> None:
    offsets = np.array([[8.0, 0.0]])  # neighbour 8 m ahead, safety 5 m
    d_s = np.array([5.0])
    vx, vy, changed = separation_guard(5.0, 1.0, offsets, d_s, math.inf, 1.0, 5.0, 0.0, 0.0)
    assert changed
    assert (vx, vy) == pytest.approx((3.0 / 2.0, 1.0))  # closing (8 − 5)/(2·dt); sideways kept
    vx, _, _ = separation_guard(5.0, 0.0, offsets, d_s, 2.0, 0.1, 5.0, 0.0, 0.0)
    assert vx == pytest.approx(math.sqrt(2.0 * 3.0))  # the braking bound with a_max
    vx, _, changed = separation_guard(-1.0, 0.0, offsets, d_s, 2.0, 0.1, 5.0, 0.3, 0.05)
    assert (vx, changed) == (-1.0, False)  # moving away is never limited
    inside = np.array([[4.0, 0.0]])
    vx, _, _ = separation_guard(0.0, 0.0, inside, d_s, 2.0, 0.5, 5.0, 0.3, 0.05)
    assert vx == pytest.approx(-1.0)  # inside the safety distance: must back off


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
    already = LawState(
        np.zeros(10, np.int8), np.zeros(10, np.int8), np.ones(10, bool), np.zeros((10, 2))
    )
    kept = distributed_step(egos, nbrs, target, already, P, 0.1)
    assert kept.state.formed.all()  # within the 5× release tolerance


def _unformed(n: int, noise: tuple[float, float]) -> LawState:
    return LawState(
        np.zeros(n, np.int8), np.zeros(n, np.int8), np.zeros(n, bool), np.tile(noise, (n, 1))
    )


def test_formed_again_once_the_ring_looks_as_good_as_it_did_while_formed() -> None:
    pos = ring(10, 100.0)
    theta = 2 * math.pi * 3 / 10 + 0.035 * 2 * math.pi / 10  # one slot 3.5 % of a gap on
    pos[3] = [100.0 * math.cos(theta), 100.0 * math.sin(theta)]
    egos, nbrs, target, _ = swarm_views(pos)

    def formed(noise: tuple[float, float]) -> np.ndarray:
        return distributed_step(egos, nbrs, target, _unformed(10, noise), P, 0.1).state.formed

    assert not formed((0.0, 0.0)).any()  # nothing measured: the 2 % entry tolerance
    assert formed((0.0, 0.015**2)).all()  # 3 × a measured 1.5 % RMS covers 3.5 %
    assert not formed((0.0, 0.011**2)).any()  # 3 × 1.1 % does not
    # However noisy the ring was while formed, entry stays within half the release (5 %):
    # the slot 6 % on is not formed.
    theta = 2 * math.pi * 3 / 10 + 0.06 * 2 * math.pi / 10
    pos[3] = [100.0 * math.cos(theta), 100.0 * math.sin(theta)]
    egos, nbrs, target, _ = swarm_views(pos)
    assert not formed((0.0, 0.5**2)).any()


def test_the_errors_are_measured_only_while_formed() -> None:
    pos = ring(10, 100.0)
    pos[3] *= 1.002  # 0.2 m off the circle: formed, with a radius error to measure
    egos, nbrs, target, _ = swarm_views(pos)
    state = LawState(
        np.zeros(10, np.int8), np.zeros(10, np.int8), np.ones(10, bool), np.zeros((10, 2))
    )
    out = distributed_step(egos, nbrs, target, state, P, 0.1)
    assert out.state.formed.all()
    w = 0.1 / P.formed_noise_tau
    np.testing.assert_allclose(out.state.noise[:, 0], w * 0.2**2, rtol=1e-6)
    bumped = ring(10, 100.0)
    bumped[3] *= 1.2  # far off: unformed, and the noise measured so far is kept
    egos, nbrs, target, _ = swarm_views(bumped)
    lost = distributed_step(egos, nbrs, target, out.state, P, 0.1)
    assert not lost.state.formed.any()
    np.testing.assert_array_equal(lost.state.noise, out.state.noise)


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


def test_guard_holds_every_bound_when_squeezed_from_several_sides() -> None:
    # Five neighbours around the ego, all just outside the safety distance: whatever the
    # wanted velocity, the guarded one closes on none of them faster than its bound.
    angles = np.array([0.0, 1.2, 2.5, 3.7, 5.0])
    offsets = 6.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    for heading in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        vx, vy, _ = separation_guard(
            5.0 * math.cos(heading),
            5.0 * math.sin(heading),
            offsets,
            np.full(5, 5.0),
            math.inf,
            1.0,
            5.0,
            0.0,
            0.0,
        )
        closing = offsets @ np.array([vx, vy]) / 6.0
        assert (closing <= (6.0 - 5.0) / 2.0 + 1e-9).all()


def test_ring_respaces_when_a_vehicle_joins() -> None:
    pos = np.vstack([ring(7, 100.0), [[60.0, 10.0]]])  # a newcomer inside the ring
    final = _simulate(pos, np.ones((8, 8), dtype=bool), 8, 60.0)
    phi = np.sort(np.arctan2(final[:, 1], final[:, 0]))
    gaps = np.diff(np.concatenate([phi, [phi[0] + 2 * np.pi]]))
    assert gaps.std() / (2 * np.pi / 8) < 0.01
    np.testing.assert_allclose(np.hypot(final[:, 0], final[:, 1]), 100.0, atol=0.5)
