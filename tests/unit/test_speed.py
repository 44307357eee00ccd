"""The paper's saturated speed law, its inverse, and the acceleration limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.law.speed import (
    clamp_speed,
    force_for_speed,
    limit_acceleration,
    limit_acceleration_rows,
    saturate,
    saturate_rows,
)


@pytest.mark.parametrize("magnitude", [0.1, 1.0, 3.0, 50.0, 1e9])
def test_speed_is_atan_of_force_magnitude(magnitude: float) -> None:
    vx, vy = saturate(0.6 * magnitude, 0.8 * magnitude, 5.0)
    assert math.hypot(vx, vy) == pytest.approx(math.atan(magnitude) * 2 / math.pi * 5.0)
    assert vy / vx == pytest.approx(0.8 / 0.6)


def test_zero_and_non_finite_forces_give_zero_velocity() -> None:
    force = np.array([[0.0, 0.0], [np.nan, 1.0], [np.inf, 0.0], [-np.inf, np.inf]])
    np.testing.assert_array_equal(saturate_rows(force, 5.0), np.zeros((4, 2)))


def test_inverse_law_round_trips() -> None:
    for speed in (0.0, 0.5, 2.0, 4.5):
        assert saturate(force_for_speed(speed, 5.0), 0.0, 5.0)[0] == pytest.approx(speed, abs=1e-12)


def test_acceleration_limit_bounds_the_change() -> None:
    current = np.array([[0.0, 0.0], [1.0, 0.0]])
    command = np.array([[10.0, 0.0], [1.1, 0.0]])
    out = limit_acceleration_rows(command, current, 2.0, 0.5)
    np.testing.assert_allclose(out, [[1.0, 0.0], [1.1, 0.0]])
    assert limit_acceleration(10.0, 0.0, 0.0, 0.0, math.inf, 0.5) == (10.0, 0.0)


def test_clamp_speed_keeps_direction() -> None:
    assert clamp_speed(30.0, 40.0, 5.0) == pytest.approx((3.0, 4.0))
    assert clamp_speed(1.0, 0.0, 5.0) == (1.0, 0.0)
