"""The paper's saturated speed law, its inverse, and the acceleration limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.law.speed import clamp_speed, force_for_speed, limit_acceleration, saturate


@pytest.mark.parametrize("magnitude", [0.1, 1.0, 3.0, 50.0, 1e9])
def test_speed_is_atan_of_force_magnitude(magnitude: float) -> None:
    force = np.array([[0.6, 0.8]]) * magnitude
    v = saturate(force, v_max=5.0)
    assert np.hypot(*v[0]) == pytest.approx(math.atan(magnitude) * 2 / math.pi * 5.0)
    np.testing.assert_allclose(v[0] / np.hypot(*v[0]), [0.6, 0.8])


def test_zero_and_non_finite_forces_give_zero_velocity() -> None:
    force = np.array([[0.0, 0.0], [np.nan, 1.0], [np.inf, 0.0], [-np.inf, np.inf]])
    np.testing.assert_array_equal(saturate(force, 5.0), np.zeros((4, 2)))


def test_inverse_law_round_trips() -> None:
    speeds = np.array([0.0, 0.5, 2.0, 4.5])
    force = force_for_speed(speeds, 5.0)
    v = saturate(np.stack([force, np.zeros(4)], axis=1), 5.0)
    np.testing.assert_allclose(v[:, 0], speeds, atol=1e-12)


def test_acceleration_limit_bounds_the_change() -> None:
    current = np.array([[0.0, 0.0], [1.0, 0.0]])
    command = np.array([[10.0, 0.0], [1.1, 0.0]])
    out = limit_acceleration(command, current, a_max=2.0, dt=0.5)
    np.testing.assert_allclose(out, [[1.0, 0.0], [1.1, 0.0]])
    assert limit_acceleration(command, current, None, 0.5) is command


def test_clamp_speed_keeps_direction() -> None:
    out = clamp_speed(np.array([[30.0, 40.0], [1.0, 0.0]]), 5.0)
    np.testing.assert_allclose(out, [[3.0, 4.0], [1.0, 0.0]])
