"""Autopilot profiles: the registry, modes both ways, readiness and the entry sequences."""

from __future__ import annotations

import math

import pytest

from companion.autopilot.interface import (
    EntryStep,
    FlightMode,
    LandedState,
    Request,
    Telemetry,
)
from companion.autopilot.profiles import (
    UNIDENTIFIED,
    ArduPilotProfile,
    AutopilotProfile,
    Health,
    Px4Profile,
    UnknownProfile,
    profile_for,
    profile_named,
    with_position_rate,
)
from companion.autopilot.profiles.base import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MESSAGE_RATES,
    MSG_GLOBAL_POSITION_INT,
    MSG_SYS_STATUS,
    SENSOR_GPS,
    SENSOR_PREARM_CHECK,
)
from companion.config import AutopilotConfig

PX4, AP = profile_for(12), profile_for(3)
CUSTOM = 1  # base_mode: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ALL_OK = Health.from_sys_status(SENSOR_PREARM_CHECK | SENSOR_GPS, 3)


def test_registry_picks_by_heartbeat_autopilot_and_by_mavsdk_name() -> None:
    assert isinstance(PX4, Px4Profile) and PX4.name == "px4"
    assert isinstance(AP, ArduPilotProfile) and AP.name == "ardupilot"
    assert isinstance(profile_named("PX4"), Px4Profile)
    assert isinstance(profile_named("ARDUPILOT"), ArduPilotProfile)
    for other in (0, 8, 4, 255):  # GENERIC, INVALID, OPENPILOT, ...
        assert isinstance(profile_for(other), UnknownProfile)
    assert isinstance(profile_named("GENERIC"), UnknownProfile)
    assert isinstance(UNIDENTIFIED, UnknownProfile)


@pytest.mark.parametrize("profile", [profile_for(0), profile_named("GENERIC"), UNIDENTIFIED])
def test_unknown_refuses_to_fly_and_says_why(profile: AutopilotProfile) -> None:
    ready, why = profile.readiness(ALL_OK)  # even when every health bit is set
    assert not ready and why
    for what in (Request.OFFBOARD, Request.HOLD, Request.ARM, Request.TAKEOFF):
        assert profile.command_for(what, 10.0) is None
    assert profile.flight_mode(CUSTOM, 4) is FlightMode.UNKNOWN  # not ArduPilot's GUIDED
    assert profile.flight_mode(CUSTOM, 6 << 16) is FlightMode.UNKNOWN  # nor PX4's OFFBOARD
    t = Telemetry(armed=True, mode=FlightMode.OFFBOARD, landed=LandedState.ON_GROUND)
    assert profile.entry_step(t).request is None and not profile.entry_step(t).stream
    assert not profile.streams().data_streams  # no ArduPilot stream groups either


def test_unknown_reason_names_the_type() -> None:
    _, why = profile_for(0).readiness(ALL_OK)
    assert why == "autopilot type 0 is not supported: refusing to fly"


def test_unknown_may_still_land_and_return() -> None:
    land, rtl = profile_for(0).command_for(Request.LAND), profile_for(0).command_for(Request.RETURN)
    assert land is not None and land.command == MAV_CMD_NAV_LAND
    assert rtl is not None and rtl.command == MAV_CMD_NAV_RETURN_TO_LAUNCH


def test_px4_modes_both_ways() -> None:
    off, hold = PX4.command_for(Request.OFFBOARD), PX4.command_for(Request.HOLD)
    assert off is not None and off.command == MAV_CMD_DO_SET_MODE
    assert off.params[:3] == (1, 6, 0)
    assert hold is not None and hold.params[:3] == (1, 4, 3)  # AUTO.LOITER
    for spec, mode in ((off, FlightMode.OFFBOARD), (hold, FlightMode.HOLD)):
        main, sub = int(spec.params[1]), int(spec.params[2])
        assert PX4.flight_mode(CUSTOM, (main << 16) | (sub << 24)) is mode
    table = {  # custom_mode (reference table) → ours
        393216: FlightMode.OFFBOARD, 50593792: FlightMode.HOLD, 100925440: FlightMode.LAND,
        84148224: FlightMode.RETURN, 33816576: FlightMode.TAKEOFF, 196608: FlightMode.MANUAL,
        67371008: FlightMode.OTHER,  # AUTO.MISSION
    }  # fmt: skip
    for custom, mode in table.items():
        assert PX4.flight_mode(CUSTOM, custom) is mode
    assert PX4.flight_mode(0, 393216) is FlightMode.UNKNOWN  # custom mode not enabled


def test_ardupilot_modes_both_ways() -> None:
    off, hold = AP.command_for(Request.OFFBOARD), AP.command_for(Request.HOLD)
    assert off is not None and off.command == MAV_CMD_DO_SET_MODE and off.params[:2] == (1, 4)
    assert hold is not None and hold.params[:2] == (1, 17)  # BRAKE
    assert AP.flight_mode(CUSTOM, 4) is FlightMode.OFFBOARD
    assert AP.flight_mode(CUSTOM, 17) is FlightMode.HOLD
    assert AP.flight_mode(CUSTOM, 9) is FlightMode.LAND
    assert AP.flight_mode(CUSTOM, 6) is FlightMode.RETURN
    assert AP.flight_mode(CUSTOM, 0) is FlightMode.MANUAL
    assert AP.flight_mode(CUSTOM, 3) is FlightMode.OTHER  # AUTO
    assert AP.flight_mode(CUSTOM, 393216) is FlightMode.OTHER  # PX4's number means nothing


@pytest.mark.parametrize("profile", [PX4, AP])
def test_common_commands(profile: AutopilotProfile) -> None:
    arm, takeoff = profile.command_for(Request.ARM), profile.command_for(Request.TAKEOFF, 12.0)
    land, rtl = profile.command_for(Request.LAND), profile.command_for(Request.RETURN)
    assert arm is not None and arm.command == MAV_CMD_COMPONENT_ARM_DISARM and arm.params[0] == 1
    assert takeoff is not None and takeoff.command == MAV_CMD_NAV_TAKEOFF
    assert takeoff.params[6] == 12.0 and math.isnan(takeoff.params[3])
    assert land is not None and land.command == MAV_CMD_NAV_LAND
    assert rtl is not None and rtl.command == MAV_CMD_NAV_RETURN_TO_LAUNCH


def test_px4_readiness_is_its_prearm_and_gps_bits() -> None:
    assert PX4.readiness(ALL_OK) == (True, "")
    for health in (
        Health(),  # nothing reported yet
        Health.from_sys_status(SENSOR_GPS, 3),  # pre-arm checks fail
        Health.from_sys_status(SENSOR_PREARM_CHECK, 3),  # GPS unhealthy
    ):
        ready, why = PX4.readiness(health)
        assert not ready and why
    assert "pre-arm" in PX4.readiness(Health.from_sys_status(SENSOR_GPS, 3))[1]
    assert PX4.readiness(Health.from_sys_status(SENSOR_PREARM_CHECK | SENSOR_GPS, 0))[0]


def test_ardupilot_readiness_is_its_prearm_bit_after_a_3d_fix() -> None:
    assert AP.readiness(Health.from_sys_status(SENSOR_PREARM_CHECK | SENSOR_GPS, 3)) == (True, "")
    assert not AP.readiness(Health())[0]  # nothing reported yet
    ready, why = AP.readiness(Health.from_sys_status(SENSOR_PREARM_CHECK | SENSOR_GPS, 2))
    assert not ready and "fix" in why
    ready, why = AP.readiness(Health.from_sys_status(SENSOR_PREARM_CHECK, 3))
    assert not ready and "GPS" in why
    # GPS fixed and healthy while the EKF settles: not ready (it would refuse to arm).
    ready, why = AP.readiness(Health.from_sys_status(SENSOR_GPS, 3))
    assert not ready and "pre-arm" in why


def test_streams() -> None:
    for profile in (PX4, AP):
        rates = profile.streams().message_rates
        assert rates[MSG_GLOBAL_POSITION_INT] >= 20.0 and MSG_SYS_STATUS in rates
    assert not PX4.streams().data_streams
    assert set(AP.streams().data_streams) == {6, 2, 12}  # POSITION, EXTENDED_STATUS, EXTRA3


def test_the_position_rate_is_the_configs() -> None:
    assert AutopilotConfig().position_rate_hz == 50.0  # the profiles' default
    assert MESSAGE_RATES[MSG_GLOBAL_POSITION_INT] == 50.0
    plan = with_position_rate(PX4.streams(), 20.0)
    assert plan.message_rates[MSG_GLOBAL_POSITION_INT] == 20.0
    assert plan.message_rates[MSG_SYS_STATUS] == PX4.streams().message_rates[MSG_SYS_STATUS]
    assert PX4.streams().message_rates[MSG_GLOBAL_POSITION_INT] == 50.0  # not changed in place


def _entry(profile: AutopilotProfile, t: Telemetry) -> list[EntryStep]:
    """Step the entry sequence, the autopilot doing what each request asks."""
    steps = []
    for _ in range(6):
        step = profile.entry_step(t)
        steps.append(step)
        if step.request is Request.OFFBOARD:
            t.mode = FlightMode.OFFBOARD
        elif step.request is Request.ARM:
            t.armed = True
        elif step.request is Request.TAKEOFF:
            t.landed = LandedState.TAKEOFF
        else:
            break
    return steps


def test_px4_entry_streams_then_offboard_then_arm() -> None:
    t = Telemetry(mode=FlightMode.HOLD, landed=LandedState.ON_GROUND)
    assert _entry(PX4, t) == [
        EntryStep(Request.OFFBOARD, True, "climb"),
        EntryStep(Request.ARM, True, "climb"),
        EntryStep(None, True, "climb"),
    ]


def test_ardupilot_entry_guided_arm_takeoff_without_setpoints() -> None:
    t = Telemetry(mode=FlightMode.OTHER, landed=LandedState.ON_GROUND)
    assert _entry(AP, t) == [
        EntryStep(Request.OFFBOARD, False, "takeoff"),
        EntryStep(Request.ARM, False, "takeoff"),
        EntryStep(Request.TAKEOFF, False, "takeoff"),
        EntryStep(None, False, "takeoff"),
    ]


def test_entry_goes_back_when_the_autopilot_does() -> None:
    t = Telemetry(armed=True, mode=FlightMode.HOLD, landed=LandedState.IN_AIR)
    assert PX4.entry_step(t).request is Request.OFFBOARD  # left offboard: ask again
    assert AP.entry_step(t).request is Request.OFFBOARD
    t.mode = FlightMode.OFFBOARD
    assert AP.entry_step(t).request is None  # in the air: no second take-off
