"""The separation guard with an autopilot that lags (first order, τ) and a stale state.

Two vehicles close head-on at Vmax, each commanding the guarded velocity toward the other
every control period from a state ``AGE`` seconds old, each tracking its setpoint to first
order with time constant τ under an acceleration cap (the simulator's vehicle model,
``sim_bridge.vehicle``). The bound before 2026-12-16, ``min(m/(2·dt), √(a·m))``, assumed
an instant response: with τ = 0.3 s it lets them inside d_s; the lag-aware bound never does.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from companion.config import CompanionConfig
from companion.law.params import DistributedParams
from companion.law.separation import (
    _bound,
    lag_command,
    lag_slope,
    lag_speed,
    separation_guard,
)
from swarm_common.config import ConfigError, load_model
from swarm_tools.formation_sim.config import FormationSimConfig

D_S = 5.0
V_MAX = 5.0
A_MAX = 3.0
DT = 0.05  # control period (20 Hz)
AGE = 0.05  # age of the state the guard is computed from
SUB = 25  # physics substeps per period


def _old_bound(d: float) -> float:
    """The guard's bound before the lag was allowed for."""
    margin = d - D_S
    bound = margin / (2.0 * DT)
    if margin > 0.0:
        bound = min(bound, math.sqrt(A_MAX * margin))
    return max(bound, -V_MAX)


def _new_bound(lag: float) -> Callable[[float], float]:
    def bound(d: float) -> float:
        vx, _, _ = separation_guard(
            V_MAX, 0.0, np.array([[d, 0.0]]), np.array([D_S]), A_MAX, DT, V_MAX, lag, AGE
        )
        return vx

    return bound


def _closest(bound: Callable[[float], float], tau: float, accel: float, start: float) -> float:
    """Least gap of two vehicles flying at each other at V_MAX from ``start`` metres apart."""
    h = DT / SUB
    lag_steps = round(AGE / h)
    x = np.array([0.0, start])
    v = np.array([V_MAX, -V_MAX])
    history = [x.copy()] * (lag_steps + 1)  # history[0]: the state AGE seconds ago
    closest = start
    command = v.copy()
    for k in range(int(12.0 / h)):
        if k % SUB == 0:
            seen = history[0]
            gap = float(seen[1] - seen[0])
            command = np.array([min(V_MAX, bound(gap)), -min(V_MAX, bound(gap))])
        dv = (command - v) * min(1.0, h / tau)
        v = v + np.clip(dv, -accel * h, accel * h)
        x = x + v * h
        history = [*history[1:], x.copy()]
        closest = min(closest, float(x[1] - x[0]))
    return closest


@pytest.mark.parametrize("accel", [A_MAX, 5.0])
def test_the_old_bound_lets_lagging_vehicles_inside_the_safety_distance(accel: float) -> None:
    closest = _closest(_old_bound, 0.3, accel, 40.0)
    assert closest < D_S - 1.0  # measured 2.19 m (accel 3) and 3.70 m (accel 5)


@pytest.mark.parametrize("tau", [0.05, 0.3, 0.6])
@pytest.mark.parametrize("accel", [A_MAX, 5.0])
def test_the_lag_aware_bound_stops_them_before_the_safety_distance(
    tau: float, accel: float
) -> None:
    closest = _closest(_new_bound(tau), tau, accel, 40.0)
    assert D_S - 1e-9 <= closest < D_S + 0.1  # safe (it creeps up to d_s), and no more


def test_an_instant_autopilot_with_the_old_bound_stays_outside() -> None:
    # The lag, not the rig, makes the difference: with τ → 0 the old bound misses by only
    # what the delay closes (measured 4.95 m).
    assert _closest(_old_bound, 1e-3, 50.0, 40.0) >= D_S - 0.1


def test_the_bound_is_continuous_and_reduces_to_the_former_one_without_lag() -> None:
    for tau, delay in ((0.3, 0.0), (0.3, 0.1), (0.3, 1.05), (0.0, 0.05)):
        kappa = lag_slope(tau, delay)
        knee = 0.5 * A_MAX * kappa**2
        below, above = knee - 1e-9, knee + 1e-9
        assert lag_speed(below, A_MAX, kappa) == pytest.approx(lag_speed(above, A_MAX, kappa))
        assert lag_command(below, A_MAX, tau, kappa) == pytest.approx(
            lag_command(above, A_MAX, tau, kappa)
        )
    assert lag_slope(0.3, 0.0) == pytest.approx(4 * 0.3)  # C = m/(8τ) without delay
    assert lag_command(7.0, math.inf, 0.3, 1.2) == pytest.approx(7.0 / (8.0 * 0.3))
    # No lag and a fresh state: the former bound, exactly.
    assert _bound(8.0, D_S, math.inf, 1.0, V_MAX, 0.0, 0.0) == 1.5  # m/(2·dt)
    assert _bound(8.0, D_S, 2.0, 0.1, V_MAX, 0.0, 0.0) == pytest.approx(math.sqrt(6.0))
    # At 1 s steps the bound stays positive outside d_s (the delay exceeds 2τ).
    assert 0.0 < _bound(8.0, D_S, math.inf, 1.0, V_MAX, 0.3, 0.05) < 1.5


def test_the_compiled_guard_computes_what_the_python_one_does() -> None:
    rng = np.random.default_rng(7)
    py_guard = separation_guard.py_func  # type: ignore[attr-defined]
    for _ in range(300):
        m = int(rng.integers(1, 6))
        offsets = rng.uniform(-15.0, 15.0, (m, 2))
        margins = rng.uniform(0.0, 8.0, m)
        vx, vy = rng.uniform(-V_MAX, V_MAX, 2)
        a = float(rng.choice([A_MAX, 5.0, math.inf]))
        lag, age, dt = float(rng.choice([0.0, 0.3, 0.6])), float(rng.uniform(0, 0.2)), 0.05
        args = (float(vx), float(vy), offsets, margins, a, dt, V_MAX, lag, age)
        assert separation_guard(*args) == pytest.approx(py_guard(*args), abs=1e-12)
    for d in np.linspace(0.0, 30.0, 301):
        for lag in (0.0, 0.3):
            args2 = (float(d), D_S, A_MAX, DT, V_MAX, lag, AGE)
            assert _bound(*args2) == pytest.approx(_bound.py_func(*args2), abs=1e-12)  # type: ignore[attr-defined]


@pytest.mark.parametrize(("section", "value"), [("law", -0.1), ("safety", 3.0), ("law", "slow")])
def test_a_bad_response_lag_is_a_config_error_naming_file_and_key(
    tmp_path, section: str, value: object
) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "companion.yaml"
    path.write_text(f"{section}:\n  response_lag: {value}\n")
    with pytest.raises(ConfigError) as err:
        load_model(path, CompanionConfig)
    text = str(err.value)
    assert str(path) in text and f"{section}.response_lag" in text


def test_law_and_safety_filter_must_allow_for_the_same_lag(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "companion.yaml"
    path.write_text("law: {response_lag: 0.5}\n")
    with pytest.raises(ConfigError) as err:
        load_model(path, CompanionConfig)
    assert "response_lag" in str(err.value) and str(path) in str(err.value)
    path.write_text("law: {response_lag: 0.5}\nsafety: {response_lag: 0.5}\n")
    assert load_model(path, CompanionConfig).safety.response_lag == 0.5


def test_offline_the_guard_allows_for_the_simulated_lag_unless_the_law_sets_its_own() -> None:
    for law in ({"radius": 15.0}, DistributedParams(radius=15.0)):  # a mapping or a model
        cfg = FormationSimConfig(distributed=law, vehicle_tau=0.2)  # type: ignore[arg-type]
        assert (cfg.distributed.response_lag, cfg.distributed.report_age) == (0.2, 0.0)
    own = DistributedParams(radius=15.0, response_lag=0.5)
    cfg = FormationSimConfig(distributed=own, vehicle_tau=0.2)
    assert (cfg.distributed.response_lag, cfg.distributed.report_age) == (0.5, 0.0)
