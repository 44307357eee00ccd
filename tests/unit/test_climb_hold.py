"""The climb holds its horizontal start against take-off drift, and keeps its neighbours at
the safety distance: a pure model of two vehicles climbing side by side."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.mission import climb
from companion.mission.climb import climb_hold
from companion.safety import Obstacles, OwnState, SafetyConfig, SafetyFilter

SAFETY = 3.0
DT_SIM = 0.01
TICK = 0.05  # s, the daemon's 20 Hz
DELAY = 0.1  # s from the autopilot's state to the velocity it then flies
TAU = 0.3  # s, velocity tracking (the simulator's vehicle)
DRIFT_M = 2.65  # m of take-off drift over DRIFT_T (the persona's 2.3 m, +15 %)
DRIFT_T = 5.0
BIAS = 0.2  # m/s of tracking error, one standard deviation, held toward the other


def drift_speed(t: float) -> float:
    """The simulator's take-off wander: a smoothstep's slope, peak 1.5 × mean at DRIFT_T/2."""
    if not 0.0 <= t < DRIFT_T:
        return 0.0
    u = t / DRIFT_T
    return DRIFT_M * 6.0 * u * (1.0 - u) / DRIFT_T


def closest_in_climb(margin: float, apart: float = 4.0, seconds: float = 8.0) -> float:
    """Two vehicles ``apart`` m apart drifting straight at each other while they climb, each
    flown by :func:`climb_hold` through its own safety filter: their closest approach."""
    cfg = SafetyConfig(safety_distance=SAFETY, climb_margin=margin)
    pos = [np.array([0.0, 0.0]), np.array([apart, 0.0])]
    start = [p.copy() for p in pos]
    vel = [np.zeros(2), np.zeros(2)]
    toward = [np.array([1.0, 0.0]), np.array([-1.0, 0.0])]
    cmd = [np.zeros(2), np.zeros(2)]
    filters = [SafetyFilter(cfg), SafetyFilter(cfg)]
    lag = round(DELAY / DT_SIM)
    past: list[list[np.ndarray]] = []
    closest = math.inf
    for k in range(round(seconds / DT_SIM)):
        t = k * DT_SIM
        seen = past[-lag] if len(past) >= lag else [p.copy() for p in pos]
        if k % round(TICK / DT_SIM) == 0:
            for i in (0, 1):
                own = OwnState(np.array([*seen[i], -5.0]), np.array([*vel[i], -2.0]), 0.0)
                want = np.array([*climb_hold(start[i], seen[i]), -2.0])
                offsets = np.array([[*(seen[1 - i] - seen[i]), 0.0]])
                out = filters[i].filter(
                    want, own, offsets, np.zeros(1), False, t, TICK,
                    Obstacles(np.zeros((0, 2)), np.zeros(0)), extra_margin=cfg.climb_margin,
                )  # fmt: skip
                cmd[i] = out.velocity[:2]
        for i in (0, 1):
            wanted = cmd[i] + BIAS * toward[i]
            vel[i] = vel[i] + (wanted - vel[i]) * DT_SIM / TAU
            pos[i] = pos[i] + (vel[i] + drift_speed(t) * toward[i]) * DT_SIM
        past.append([p.copy() for p in pos])
        closest = min(closest, float(np.linalg.norm(pos[0] - pos[1])))
    return closest


def test_the_hold_points_back_to_the_start_and_is_capped() -> None:
    v = climb_hold(np.array([0.0, 0.0]), np.array([0.2, -10.0]))
    assert v[0] == pytest.approx(-climb.CLIMB_HOLD_GAIN * 0.2)
    assert v[1] == climb.CLIMB_HOLD_MAX
    assert np.all(climb_hold(np.array([1.0, 2.0]), np.array([1.0, 2.0])) == 0.0)


def test_two_vehicles_drifting_at_each_other_in_the_climb_keep_the_safety_distance() -> None:
    assert closest_in_climb(SafetyConfig().climb_margin) >= SAFETY


def test_the_former_hold_without_the_climb_margin_came_below_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The model can fail: 1.5 /s and no margin, the hold measured 17 of 20 with."""
    monkeypatch.setattr(climb, "CLIMB_HOLD_GAIN", 1.5)
    assert closest_in_climb(0.0) < SAFETY


def test_the_climb_margin_turns_a_vehicle_away_before_the_safety_distance() -> None:
    cfg = SafetyConfig(safety_distance=SAFETY)
    own = OwnState(np.array([0.0, 0.0, -5.0]), np.zeros(3), 0.0)
    offsets = np.array([[SAFETY + 0.2, 0.0, 0.0]])  # inside the margin, outside the distance
    toward = np.array([0.5, 0.0, -2.0])
    plain = SafetyFilter(cfg).filter(toward, own, offsets, np.zeros(1), False, 0.0, TICK)
    wide = SafetyFilter(cfg).filter(
        toward, own, offsets, np.zeros(1), False, 0.0, TICK, extra_margin=cfg.climb_margin
    )
    assert plain.velocity[0] > 0.0  # the guard slows it 0.2 m from d_s, but lets it on
    assert "separation" in wide.reasons and wide.velocity[0] < 0.0
