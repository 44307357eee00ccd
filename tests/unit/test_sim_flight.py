"""sim_bridge's autopilot without sockets: persona flight rules, the flight, fault switching."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim_bridge import telemetry
from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.config import FaultSpec
from sim_bridge.faults import FaultSchedule, apply_fault
from sim_bridge.mavlink import Message
from sim_bridge.modes import FlightMode
from sim_bridge.personas import PX4, ArduPilot, Persona, Setpoint
from swarm_common.geodesy import GeoPoint

HOME = GeoPoint(47.397742, 8.545594, 488.0)
DT = 0.02


def test_persona_flight_rules() -> None:
    p, a = PX4(), ArduPilot()
    pp, ap = p.initial_params(7), a.initial_params(7)
    assert pp["MAV_SYS_ID"] == 7 and ap["SYSID_THISMAV"] == 7
    assert "SYSID_THISMAV" not in pp and "MAV_SYS_ID" not in ap  # each its own names
    assert p.land_speed(pp) == pytest.approx(0.7) and a.land_speed(ap) == pytest.approx(0.5)
    assert p.rtl_altitude(pp) == 30.0 and a.rtl_altitude(ap) == 15.0
    assert p.takeoff_altitude(HOME.alt_m + 8.0, HOME.alt_m, pp) == pytest.approx(8.0)  # AMSL
    assert p.takeoff_altitude(math.nan, HOME.alt_m, pp) == pp["MIS_TAKEOFF_ALT"]
    assert a.takeoff_altitude(8.0, HOME.alt_m, ap) == 8.0  # above home
    assert all(a.takeoff_altitude(v, HOME.alt_m, ap) is None for v in (0.0, math.nan, 1001.0))
    assert p.offboard_loss_timeout(pp) == 1.0 and a.offboard_loss_timeout(ap) is None
    assert p.offboard_loss_mode({**pp, "COM_OBL_RC_ACT": 4}) == FlightMode.LAND
    assert p.velocity_timeout(pp) is None and a.velocity_timeout(ap) == 3.0
    assert p.disarm_delay(pp, True) == 2.0 and p.disarm_delay(pp, False) == 10.0
    assert a.disarm_delay(ap, True) == a.disarm_delay(ap, False) == 10.0
    assert p.accepts_setpoint(FlightMode.HOLD) and not a.accepts_setpoint(FlightMode.HOLD)
    assert p.api_stream_hz and not a.api_stream_hz and not a.serial_stream_hz


def _autopilot(persona: Persona) -> tuple[Autopilot, list[tuple[str, Message]]]:
    ap = Autopilot(1, persona, HOME, SimAutopilotSettings(ready_after=1.0), 0.0)
    sent: list[tuple[str, Message]] = []
    for name in ("api", "gcs"):
        ap.add_link(name, telemetry.Streams({}, 50.0), lambda m, n=name: sent.append((n, m)))
    return ap, sent


def _run(ap: Autopilot, t0: float, seconds: float, setpoint: Setpoint | None = None) -> float:
    t = t0
    for _ in range(round(seconds / DT)):
        t += DT
        if setpoint is not None:
            ap.flight.take_setpoint(setpoint, t)
        ap.tick(t, DT)
    return t


CLIMB = Setpoint(None, (0.0, 0.0, -1.0), None, None, mav.MAV_FRAME_LOCAL_NED)


def test_px4_offboard_needs_proof_of_life_and_fails_safe() -> None:
    ap, sent = _autopilot(PX4())
    f = ap.flight
    assert f.request_arm(True, False) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # not ready
    assert any(m.get_type() == "STATUSTEXT" for _, m in sent)
    t = _run(ap, 0.0, 1.5)
    assert f.set_mode(FlightMode.OFFBOARD, "test") == mav.MAV_RESULT_TEMPORARILY_REJECTED
    t = _run(ap, t, 0.2, CLIMB)
    sent.clear()
    assert f.set_mode(FlightMode.OFFBOARD, "test") == mav.MAV_RESULT_ACCEPTED
    assert sorted(n for n, m in sent if m.get_type() == "HEARTBEAT") == ["api", "gcs"]
    assert f.request_arm(True, False) == mav.MAV_RESULT_ACCEPTED
    t = _run(ap, t, 3.0, CLIMB)
    assert ap.state.pos[2] < -1.0 and ap.mode == FlightMode.OFFBOARD
    assert f.request_arm(False, False) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # in the air
    _run(ap, t, 1.5)  # setpoints stop: COM_OF_LOSS_T, then COM_OBL_RC_ACT (Position)
    assert ap.mode == FlightMode.POSITION and ap.counters["offboard_loss_failsafe"] == 1


def test_ardupilot_guided_takeoff_and_gps_loss_failsafe() -> None:
    ap, _ = _autopilot(ArduPilot())
    f = ap.flight
    t = _run(ap, 0.0, 1.5)
    assert f.takeoff(5.0) == mav.MAV_RESULT_FAILED  # not armed in GUIDED
    assert f.set_mode(FlightMode.OFFBOARD, "test") == mav.MAV_RESULT_ACCEPTED
    assert f.request_arm(True, False) == mav.MAV_RESULT_ACCEPTED
    assert f.takeoff(0.0) == mav.MAV_RESULT_DENIED
    assert f.takeoff(5.0) == mav.MAV_RESULT_ACCEPTED and ap.mode == FlightMode.TAKEOFF
    t = _run(ap, t, 8.0)
    assert ap.mode == FlightMode.OFFBOARD  # a GUIDED takeoff ends in GUIDED, holding
    assert ap.state.pos[2] == pytest.approx(-5.0, abs=0.2)
    f.take_setpoint(CLIMB, t)
    assert ap.counters["setpoint_accepted"] == 1
    apply_fault(ap, "gps_loss", True, None, t)
    t = _run(ap, t, 0.1)
    assert ap.mode == FlightMode.LAND and f.failsafe
    f.take_setpoint(CLIMB, t)
    assert ap.counters["setpoint_ignored_mode"] == 1  # dropped outside GUIDED
    _run(ap, t, 15.0)
    assert ap.state.on_ground and not ap.armed  # disarmed on touchdown in LAND


def test_faults_switch_state_in_one_place_and_follow_the_schedule() -> None:
    ap, _ = _autopilot(PX4())
    apply_fault(ap, "link_loss", True, 0.25, 0.0)
    apply_fault(ap, "link_latency", True, None, 0.0)
    assert ap.faults.link.loss == 0.25 and ap.faults.link.latency == 0.5
    apply_fault(ap, "reboot", True, None, 0.0)
    assert ap.flight.rebooting and ap.counters["fault_reboot_on"] == 1
    with pytest.raises(ValueError):
        apply_fault(ap, "nonsense", True, None, 0.0)
    schedule = FaultSchedule(
        [
            FaultSpec(vehicle=1, kind="gps_loss", at=2.0, duration=1.0),
            FaultSpec(vehicle=0, kind="reboot"),
        ]
    )
    assert [(s.vehicle, s.kind, s.on) for s in schedule.due(0.0)] == [(0, "reboot", True)]
    assert [(s.vehicle, s.on) for s in schedule.due(2.0)] == [(1, True)]
    assert schedule.due(2.5) == []
    assert [(s.vehicle, s.kind, s.on) for s in schedule.due(3.0)] == [(1, "gps_loss", False)]
