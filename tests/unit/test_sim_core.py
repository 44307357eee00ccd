"""sim_bridge's pure parts: vehicle model, personas, streams, geodesy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim_bridge import telemetry
from sim_bridge.modes import FlightMode
from sim_bridge.personas import PX4, ArduPilot
from sim_bridge.vehicle import Target, VehicleLimits, VehicleState, step
from swarm_common.geodesy import GeoPoint, geodetic_to_ned, ned_to_geodetic

L = VehicleLimits()


def _fly(target: Target, seconds: float, state: VehicleState | None = None) -> VehicleState:
    s = state or VehicleState(thrust=True)
    for _ in range(round(seconds / 0.02)):
        s = step(s, target, L, 0.02)
    return s


def test_velocity_tracking_respects_acceleration_and_speed_limits() -> None:
    s = VehicleState(thrust=True)
    s = step(s, Target(velocity=np.array([100.0, 0.0, 0.0])), L, 0.02)
    assert s.vel[0] <= L.max_accel_xy * 0.02 + 1e-12
    s = _fly(Target(velocity=np.array([100.0, 0.0, -100.0])), 10.0)
    assert np.hypot(s.vel[0], s.vel[1]) == pytest.approx(L.max_speed_xy)
    assert -s.vel[2] == pytest.approx(L.max_climb)
    s = _fly(Target(velocity=np.array([0.0, 0.0, 100.0])), 3.0, s)
    assert s.vel[2] <= L.max_descent + 1e-9


def test_ground_contact_and_free_fall_without_thrust() -> None:
    s = _fly(Target(velocity=np.array([0.0, 0.0, 5.0])), 1.0)  # pushing down on the ground
    assert s.on_ground and s.pos[2] == 0.0
    s = _fly(Target(velocity=np.array([0.0, 0.0, -3.0])), 3.0)
    assert not s.on_ground and s.pos[2] < -5
    s.thrust = False
    s = _fly(Target(), 5.0, s)
    assert s.on_ground and s.pos[2] == 0.0 and not s.vel.any()


def test_position_target_and_yaw() -> None:
    s = _fly(Target(position=np.array([10.0, -5.0, -4.0]), yaw=math.pi / 2), 15.0)
    np.testing.assert_allclose(s.pos, [10.0, -5.0, -4.0], atol=0.05)
    assert s.yaw == pytest.approx(math.pi / 2, abs=0.01)


def test_battery_drains_only_in_the_air() -> None:
    assert _fly(Target(), 10.0).battery == 1.0
    assert _fly(Target(velocity=np.array([0, 0, -1.0])), 10.0).battery < 1.0


def test_px4_custom_modes_match_the_reference_table() -> None:
    p = PX4()
    assert p.custom_mode(FlightMode.OFFBOARD) == 393216
    assert p.custom_mode(FlightMode.HOLD) == 50593792
    assert p.custom_mode(FlightMode.LAND) == 100925440
    assert p.mode_from_command(129, 6, 0) == FlightMode.OFFBOARD
    assert p.mode_from_command(129, 4, 3) == FlightMode.HOLD
    assert p.mode_from_command(0, 6, 0) is None  # custom-mode flag missing
    assert p.mode_from_command(math.nan, 6, 0) is None


def test_ardupilot_modes() -> None:
    a = ArduPilot()
    assert a.custom_mode(FlightMode.OFFBOARD) == 4
    assert a.custom_mode(FlightMode.TAKEOFF) == 4  # a GUIDED takeoff is GUIDED
    assert a.mode_from_command(1, 17, 0) == FlightMode.BRAKE
    assert a.mode_from_command(1, 5, 0) == FlightMode.HOLD


def _sp(mask: int, frame: int = mav.MAV_FRAME_LOCAL_NED, v=(1.0, 2.0, 0.0), p=(0.0, 0.0, 0.0)):
    return mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, *p, *v, 0, 0, 0, 0.5, 0.1
    )


def test_px4_setpoint_rules() -> None:
    p = PX4()
    sp = p.decode_setpoint(_sp(2503), yaw_now=0.0)  # MAVSDK set_velocity_ned
    assert (
        sp is not None and sp.velocity == (1.0, 2.0, 0.0) and sp.yaw == 0.5 and sp.yaw_rate is None
    )
    body = p.decode_setpoint(_sp(1479, mav.MAV_FRAME_BODY_NED), yaw_now=math.pi / 2)
    assert body.velocity == pytest.approx((-2.0, 1.0, 0.0))  # rotated by yaw only
    assert p.decode_setpoint(_sp(2503, mav.MAV_FRAME_LOCAL_OFFSET_NED), 0.0) is None
    assert p.decode_setpoint(_sp(2503 | 512), 0.0) is None  # FORCE_SET
    assert p.decode_setpoint(_sp(2503, v=(math.nan, 0, 0)), 0.0) is None
    assert p.decode_setpoint(_sp(0b111111111), 0.0) is None  # nothing active


def test_ardupilot_setpoint_rules() -> None:
    a = ArduPilot()
    # Any bit of a group ignores the whole group: only x ignored → position ignored.
    sp = a.decode_setpoint(_sp(0x0DC1), 0.0)
    assert sp is not None and sp.position is None and sp.velocity == (1.0, 2.0, 0.0)
    off = a.decode_setpoint(
        _sp(0x09F8, mav.MAV_FRAME_BODY_OFFSET_NED, p=(1.0, 0.0, 0.0)), yaw_now=math.pi / 2
    )
    assert off.position == pytest.approx((0.0, 1.0, 0.0))
    assert off.yaw == pytest.approx(0.5 + math.pi / 2)  # relative in body frames
    assert a.decode_setpoint(_sp(2503, v=(2000.0, 0, 0)), 0.0) is None


def test_param_encodings() -> None:
    p, a = PX4(), ArduPilot()
    carried = p.encode_param(3, mav.MAV_PARAM_TYPE_INT32)
    assert carried != 3.0 and p.decode_param(carried, mav.MAV_PARAM_TYPE_INT32) == 3.0  # bytewise
    assert a.encode_param(3, mav.MAV_PARAM_TYPE_INT32) == 3.0  # C cast


def test_streams_intervals_defaults_and_caps() -> None:
    s = telemetry.Streams({telemetry.ATTITUDE: 100.0}, max_hz=50.0)
    assert s.interval[telemetry.ATTITUDE] == pytest.approx(0.01)
    assert s.set_interval(telemetry.GLOBAL_POSITION_INT, 100_000) == mav.MAV_RESULT_ACCEPTED
    assert s.set_interval(telemetry.GLOBAL_POSITION_INT, 1_000) == mav.MAV_RESULT_ACCEPTED
    assert s.interval[telemetry.GLOBAL_POSITION_INT] == pytest.approx(0.02)  # capped at 50 Hz
    assert s.set_interval(telemetry.ATTITUDE, -1) == mav.MAV_RESULT_ACCEPTED
    assert telemetry.ATTITUDE not in s.interval
    assert s.set_interval(telemetry.ATTITUDE, 0) == mav.MAV_RESULT_ACCEPTED  # back to default
    assert s.set_interval(9999, 1000) == mav.MAV_RESULT_UNSUPPORTED
    times = [t * 0.02 for t in range(100)]
    sent = sum(telemetry.GLOBAL_POSITION_INT in s.due(t) for t in times)
    assert sent == 100  # every physics step at the capped 50 Hz


def test_geodesy_round_trip() -> None:
    origin = GeoPoint(47.397742, 8.545594, 488.0)
    g = ned_to_geodetic(120.0, -45.0, -30.0, origin)
    n, e, d = geodetic_to_ned(g.lat_deg, g.lon_deg, g.alt_m, origin)
    assert (n, e, d) == pytest.approx((120.0, -45.0, -30.0), abs=1e-6)
    assert g.alt_m == pytest.approx(518.0, abs=0.01)


def test_a_phased_stream_starts_its_fraction_of_an_interval_late_then_keeps_its_rate() -> None:
    from sim_bridge import telemetry

    s = telemetry.Streams({telemetry.ATTITUDE: 10.0}, max_hz=50.0, phase=0.5)
    sent = [t for t in (0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.14, 0.16) if s.due(t)]
    assert sent == [0.06, 0.16]  # first at 0.05 s (the 0.06 step), then every 0.1 s
    assert telemetry.Streams({telemetry.ATTITUDE: 10.0}, max_hz=50.0).due(0.0)  # no phase: now
