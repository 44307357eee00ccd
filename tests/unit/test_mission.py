"""Paths and the neighbour-agreed progress rule."""

from __future__ import annotations

import numpy as np
import pytest

from companion.mission import Path, Phase, ProgressInputs, advance_progress, line_path, sine_path


def test_line_path_matches_the_papers_points() -> None:
    path = line_path((0, 0), (1000, 1000), 10 * 2**0.5)
    assert len(path.waypoints) == 101
    np.testing.assert_allclose(path.waypoints[1], [10.0, 10.0])
    assert path.length == pytest.approx(1000 * 2**0.5)


def test_point_tangent_and_distance() -> None:
    path = Path(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    np.testing.assert_allclose(path.point(np.array([5.0, 15.0, 99.0])), [[5, 0], [10, 5], [10, 10]])
    np.testing.assert_allclose(path.tangent(np.array([5.0, 15.0])), [[1, 0], [0, 1]])
    assert path.distance_to(np.array([5.0, 3.0])) == pytest.approx(3.0)
    assert list(path.waypoint_index(np.array([0.0, 9.9, 10.0, 20.0]))) == [0, 0, 1, 2]


def test_sine_path() -> None:
    path = sine_path((0, 0), 1000, 100, 500, 10)
    assert path.waypoints[:, 1].max() == pytest.approx(100.0, rel=0.01)
    assert path.waypoints[-1, 0] == pytest.approx(1000.0)


def test_bad_waypoints_are_refused() -> None:
    with pytest.raises(ValueError):
        Path(np.array([[0.0, np.nan]]))


def _inputs(**kw) -> ProgressInputs:
    base = dict(
        phase=np.array([Phase.FORM]),
        s=np.array([0.0]),
        speed=np.array([0.0]),
        formed=np.array([True]),
        nbr_phase=np.array([[Phase.FORM, Phase.FORM]]),
        nbr_s=np.array([[0.0, 0.0]]),
        nbr_speed=np.array([[0.0, 0.0]]),
        nbr_age=np.array([[0.0, 0.0]]),
        nbr_formed=np.array([[True, True]]),
        nbr_valid=np.array([[True, True]]),
        pred=np.array([0]),
        succ=np.array([1]),
    )
    base.update(kw)
    return ProgressInputs(**base)


def test_transit_starts_when_the_neighbourhood_is_formed_and_ramps_up() -> None:
    phase, s, speed = advance_progress(_inputs(), 2.0, 0.5, 0.1, 100.0)
    assert phase[0] == Phase.TRANSIT
    assert speed[0] == pytest.approx(0.05)  # 0.5 m/s² for 0.1 s
    assert s[0] == pytest.approx(0.005)


def test_no_transit_while_a_neighbour_is_not_formed() -> None:
    phase, s, speed = advance_progress(
        _inputs(nbr_formed=np.array([[True, False]])), 2.0, 0.5, 0.1, 100.0
    )
    assert phase[0] == Phase.FORM and s[0] == 0.0 and speed[0] == 0.0


def test_largest_heard_progress_is_adopted_and_ends_in_arrival() -> None:
    phase, s, speed = advance_progress(
        _inputs(
            formed=np.array([False]),
            nbr_phase=np.array([[Phase.TRANSIT, Phase.FORM]]),
            nbr_s=np.array([[40.0, 90.0]]),  # the FORM one's s does not count
            nbr_speed=np.array([[1.8, 3.0]]),
            nbr_age=np.array([[0.2, 0.0]]),
        ),
        2.0,
        0.5,
        0.1,
        100.0,
    )
    # ... carried over its age as far as braking at 0.5 m/s² since would take it (the mean of
    # its heard speed and the least it can have now), and that least speed is adopted
    assert phase[0] == Phase.TRANSIT
    assert s[0] == pytest.approx(40.0 + (1.8 - 0.5 * 0.5 * 0.2) * 0.2)
    assert speed[0] == pytest.approx(1.8 - 0.5 * 0.2)
    phase, s, speed = advance_progress(
        _inputs(phase=np.array([Phase.TRANSIT]), s=np.array([99.9]), speed=np.array([2.0])),
        2.0,
        0.5,
        0.1,
        100.0,
    )
    assert phase[0] == Phase.ARRIVED and s[0] == 100.0 and speed[0] == 0.0


def test_vehicles_ticking_out_of_phase_do_not_relay_one_another_forward() -> None:
    """Ten vehicles tick one after another within each period, each hearing the one before
    it at once: the centre must still move at the transit speed, not ten times faster."""
    n, dt, speed = 10, 0.05, 2.0
    s = np.zeros(n)
    stamp = np.zeros(n)  # when each vehicle last updated
    for tick in range(40):
        for i in range(n):
            now = tick * dt + i * dt / n
            j = (i - 1) % n
            _, s_i, _ = advance_progress(
                _inputs(
                    phase=np.array([Phase.TRANSIT]), s=np.array([s[i]]), speed=np.array([speed]),
                    nbr_phase=np.array([[Phase.TRANSIT, Phase.TRANSIT]]),
                    nbr_s=np.array([[s[j], s[j]]]), nbr_speed=np.array([[speed, speed]]),
                    nbr_age=np.array([[now - stamp[j], now - stamp[j]]]),
                ),
                speed, 0.5, dt, 1000.0,
            )  # fmt: skip
            s[i], stamp[i] = s_i[0], now
    assert s.max() == pytest.approx(40 * dt * speed, rel=0.03)


def test_centre_slows_down_when_the_neighbourhood_breaks() -> None:
    _, _, speed = advance_progress(
        _inputs(phase=np.array([Phase.TRANSIT]), speed=np.array([2.0]), formed=np.array([False])),
        2.0,
        0.5,
        0.1,
        100.0,
    )
    assert speed[0] == pytest.approx(1.95)


def test_progress_with_nobody_heard() -> None:
    empty = np.zeros((1, 0))
    phase, s, _ = advance_progress(
        _inputs(
            nbr_phase=empty.astype(np.int64),
            nbr_s=empty,
            nbr_speed=empty,
            nbr_age=empty,
            nbr_formed=empty.astype(bool),
            nbr_valid=empty.astype(bool),
            pred=np.array([-1]),
            succ=np.array([-1]),
        ),
        2.0,
        0.5,
        0.1,
        100.0,
    )
    assert phase[0] == Phase.FORM and s[0] == 0.0  # alone: no neighbourhood, no transit


def test_centre_brakes_to_stop_at_the_end_of_the_path() -> None:
    inp = _inputs(phase=np.array([Phase.TRANSIT]), s=np.array([99.0]), speed=np.array([2.0]))
    _, _, speed = advance_progress(inp, 2.0, 0.5, 0.1, 100.0)
    assert speed[0] == pytest.approx(1.95)  # √(2 · 0.5 · 1) = 1 wanted: slowing at 0.5 m/s²
    s, v, phase = np.array([90.0]), np.array([2.0]), np.array([Phase.TRANSIT])
    last = v[0]
    for _ in range(400):
        inp = _inputs(phase=phase, s=s, speed=v)
        phase, s, v = advance_progress(inp, 2.0, 0.5, 0.1, 100.0)
        if phase[0] == Phase.ARRIVED:
            break
        assert v[0] <= last + 1e-12  # never speeding up again once braking
        last = v[0]
    assert phase[0] == Phase.ARRIVED and s[0] == pytest.approx(100.0, abs=1e-3)
    assert last < 0.4  # it reaches the end almost stopped (it came in at 2 m/s)
