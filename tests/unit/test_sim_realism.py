"""The simulator's take-off drift and tracking error, and ArduPilot's GCS failsafe."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.config import FleetConfig, Realism
from sim_bridge.modes import FlightMode
from sim_bridge.personas import PX4, ArduPilot, Persona, Setpoint
from sim_bridge.realism import Disturbance, RealismNumbers, realism_numbers
from swarm_common.geodesy import GeoPoint

HOME = GeoPoint(47.397742, 8.545594, 488.0)
DT = 0.02
CLIMB = Setpoint(None, (0.0, 0.0, -2.0), None, None, mav.MAV_FRAME_LOCAL_NED)


def _autopilot(persona: Persona, realism: RealismNumbers | None, seed: int = 0) -> Autopilot:
    settings = SimAutopilotSettings(ready_after=0.5, realism=realism, realism_seed=seed)
    return Autopilot(1, persona, HOME, settings, 0.0)


def _offboard_climb(ap: Autopilot, seconds: float) -> list[np.ndarray]:
    """Arm in OFFBOARD and climb at 2 m/s (as a companion does); the truth each step."""
    f, t, out = ap.flight, 0.0, []
    for _ in range(round(0.6 / DT)):
        t += DT
        f.take_setpoint(CLIMB, t)
        ap.tick(t, DT)
    assert f.set_mode(FlightMode.OFFBOARD, "test") == mav.MAV_RESULT_ACCEPTED
    assert f.request_arm(True, False) == mav.MAV_RESULT_ACCEPTED
    for _ in range(round(seconds / DT)):
        t += DT
        f.take_setpoint(CLIMB, t)
        ap.tick(t, DT)
        out.append(ap.state.pos.copy())
    return out


def test_off_by_default_and_the_persona_owns_the_numbers() -> None:
    assert FleetConfig().realism.enabled is False
    assert realism_numbers(Realism(), PX4.realism) is None
    on = realism_numbers(Realism(enabled=True, tracking_noise=0.1), PX4.realism)
    assert on == RealismNumbers(PX4.realism.takeoff_drift, 5.0, 0.1, 1.0)
    with pytest.raises(ValueError):
        Realism(enabled=True, takeoff_drift=float("nan"))
    with pytest.raises(ValueError):
        Realism(enabled=True, tracking_noise=-0.1)


def test_without_realism_a_climb_goes_straight_up() -> None:
    path = _offboard_climb(_autopilot(PX4(), None), 6.0)
    assert float(np.hypot(*path[-1][:2])) < 1e-9


def test_takeoff_drift_reaches_about_the_persona_s_two_metres() -> None:
    numbers = RealismNumbers(takeoff_drift=2.3, drift_time=5.0)
    sideways = []
    for seed in range(20):
        path = _offboard_climb(_autopilot(PX4(), numbers, seed), 7.0)
        sideways.append(float(np.hypot(*path[-1][:2])))
        assert float(np.hypot(*(path[-1][:2] - path[-50][:2]))) < 0.05  # over, then still
    assert min(sideways) >= 1.7 and max(sideways) <= 2.7, sideways
    assert np.mean(sideways) == pytest.approx(2.2, abs=0.3)
    again = _offboard_climb(_autopilot(PX4(), numbers, 3), 7.0)[-1]
    assert float(np.hypot(*again[:2])) == sideways[3]  # deterministic per seed


def test_the_autopilot_s_own_takeoff_drifts_too_and_holds_where_it_ends() -> None:
    ap = _autopilot(ArduPilot(), RealismNumbers(takeoff_drift=2.0, drift_time=4.0), seed=1)
    f, t = ap.flight, 0.0
    for _ in range(round(0.6 / DT)):
        t += DT
        ap.tick(t, DT)
    f.set_mode(FlightMode.OFFBOARD, "test")
    f.request_arm(True, False)
    assert f.takeoff(5.0) == mav.MAV_RESULT_ACCEPTED
    for _ in range(round(10.0 / DT)):
        t += DT
        ap.tick(t, DT)
    assert ap.mode == FlightMode.OFFBOARD
    assert 1.5 <= float(np.hypot(*ap.state.pos[:2])) <= 2.5  # not pulled back


def test_tracking_noise_is_first_order_filtered_with_the_given_spread() -> None:
    d = Disturbance(RealismNumbers(tracking_noise=0.2, noise_tau=1.0), seed=5, sysid=1)
    samples = []
    for _ in range(100_000):
        d.step(DT, in_air=True)
        samples.append(d.noise[:2].copy())
    x = np.array(samples)
    assert x.std(axis=0) == pytest.approx([0.2, 0.2], rel=0.15)
    assert abs(x.mean()) < 0.03
    lag = round(1.0 / DT)  # correlation after one time constant: e^-1
    r = np.corrcoef(x[:-lag, 0], x[lag:, 0])[0, 1]
    assert r == pytest.approx(np.exp(-1.0), abs=0.08)
    d.step(DT, in_air=False)
    assert not d.noise.any()  # on the ground: nothing


def test_tracking_noise_disturbs_a_velocity_setpoint_by_about_its_spread() -> None:
    ap = _autopilot(PX4(), RealismNumbers(tracking_noise=0.2, noise_tau=1.0), seed=2)
    _offboard_climb(ap, 3.0)
    f, t, err = ap.flight, ap.flight.now, []
    fly = Setpoint(None, (1.0, 0.0, 0.0), None, None, mav.MAV_FRAME_LOCAL_NED)
    for _ in range(round(60.0 / DT)):
        t += DT
        f.take_setpoint(fly, t)
        ap.tick(t, DT)
        err.append(ap.state.vel[:2] - (1.0, 0.0))
    spread = np.array(err).std(axis=0)
    assert ((spread > 0.08) & (spread < 0.3)).all(), spread


def test_ardupilot_gcs_failsafe_lands_after_its_gcs_falls_silent() -> None:
    ap = _autopilot(ArduPilot(), None)
    ap.params.update({"SYSID_MYGCS": 1, "FS_GCS_TIMEOUT": 3.0, "FS_GCS_ENABLE": 5})
    f, t = ap.flight, 0.0
    for _ in range(round(0.6 / DT)):
        t += DT
        f.heard_heartbeat(1, t)
        ap.tick(t, DT)
    f.set_mode(FlightMode.OFFBOARD, "test")
    f.request_arm(True, False)
    f.takeoff(5.0)
    for _ in range(round(8.0 / DT)):
        t += DT
        f.heard_heartbeat(9, t)  # somebody else's heartbeat does not count …
        if t < 5.0:
            f.heard_heartbeat(1, t)  # … ours stops at t = 5 s
        ap.tick(t, DT)
        if ap.mode == FlightMode.LAND:
            break
    assert ap.mode == FlightMode.LAND and ap.counters["gcs_failsafe"] == 1
    assert t == pytest.approx(8.0, abs=0.05)  # 5 s + FS_GCS_TIMEOUT


def test_no_gcs_failsafe_before_its_gcs_was_ever_heard_or_when_off() -> None:
    ap = _autopilot(ArduPilot(), None)
    ap.params.update({"FS_GCS_ENABLE": 5, "FS_GCS_TIMEOUT": 2.0})  # SYSID_MYGCS 255: silent
    f, t = ap.flight, 0.0
    for _ in range(round(0.6 / DT)):
        t += DT
        ap.tick(t, DT)
    f.set_mode(FlightMode.OFFBOARD, "test")
    f.request_arm(True, False)
    f.takeoff(5.0)
    for _ in range(round(8.0 / DT)):
        t += DT
        ap.tick(t, DT)
    assert ap.mode == FlightMode.OFFBOARD and ap.counters["gcs_failsafe"] == 0
    assert ArduPilot().gcs_failsafe(ArduPilot().initial_params(1)) is None  # stock: off
