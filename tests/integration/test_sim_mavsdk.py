"""Real MAVSDK (the `mavsdk` package, its bundled libcmavsdk) against both personas."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Offboard, VelocityBodyYawspeed, VelocityNedYaw
from mavsdk.plugins.telemetry import Telemetry

from swarm_common.geodesy import ned_to_geodetic
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import LAND_FAST, fleet_config, running, wait_for

pytestmark = pytest.mark.integration


@contextmanager
def ground_station(ports: PortBlock) -> Iterator[Any]:
    """MAVSDK as a ground station on the simulator's API port: its first autopilot."""
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{ports.api_remote}")
        system = sdk.first_autopilot(10.0)
        assert system is not None
        yield system
    finally:
        sdk.destroy()


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_mavsdk_connects_arms_takes_off_flies_offboard_and_lands(
    persona: str, ports: PortBlock
) -> None:
    cfg = fleet_config(
        ports, vehicles=1, persona=persona, ports={"gcs_local": None}, params=LAND_FAST[persona]
    )
    with running(cfg) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        with ground_station(ports) as system:
            tel, act, off = Telemetry(system), Action(system), Offboard(system)
            if persona == "ardupilot":  # ArduPilot streams only what is asked for
                tel.set_rate_position(10.0)
                tel.set_rate_position_velocity_ned(10.0)
                tel.set_rate_in_air(5.0)
                tel.set_rate_health(5.0)
            assert wait_for(tel.health_all_ok, 15.0), tel.health()
            act.arm()
            assert wait_for(tel.armed, 3.0)
            act.takeoff()
            assert wait_for(lambda: tel.position().relative_altitude_m > 1.8, 10.0)
            assert wait_for(tel.in_air, 3.0)

            off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
            off.start()

            def fly(setpoint: Any) -> np.ndarray:
                """Fly ``setpoint`` (MAVSDK streams it, at 20 Hz) for 3 s: the simulator's
                displacement per second of its own time. MAVSDK's telemetry saw the same."""
                t0, p0 = ft.call(lambda: (ft.fleet.sim_time(), ap.state.pos.copy()))
                seen0 = tel.position_velocity_ned().position
                (off.set_velocity_ned if isinstance(setpoint, VelocityNedYaw)
                 else off.set_velocity_body)(setpoint)  # fmt: skip
                time.sleep(3.0)
                t1, p1 = ft.call(lambda: (ft.fleet.sim_time(), ap.state.pos.copy()))
                seen1 = tel.position_velocity_ned().position
                seen = np.array([seen1.north_m - seen0.north_m, seen1.east_m - seen0.east_m])
                assert seen == pytest.approx((p1 - p0)[:2], abs=1.5)  # telemetry lags a little
                return (p1 - p0)[:2] / (t1 - t0)

            north = fly(VelocityNedYaw(2.0, 0.0, 0.0, 0.0))
            assert north[0] == pytest.approx(2.0, abs=0.5) and abs(north[1]) < 0.2, north
            assert off.is_active()
            east = fly(VelocityBodyYawspeed(0.0, 2.0, 0.0, 0.0))  # right = east at yaw 0
            assert east[1] == pytest.approx(2.0, abs=0.5), east  # (north: still braking)
            assert ap.counters["setpoint_accepted"] > 60  # about 20 Hz for 6 s

            off.stop()
            assert not off.is_active()
            act.land()
            assert wait_for(lambda: not tel.armed(), 25.0)
            assert not tel.in_air()
            assert ap.state.on_ground


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_mavsdk_goto_location_moves_the_vehicle_there(persona: str, ports: PortBlock) -> None:
    """``Action.goto_location`` (DO_REPOSITION) was answered UNSUPPORTED: the vehicle now
    flies to the point (30 m north, 20 m west, 12 m above home) and holds there."""
    cfg = fleet_config(ports, vehicles=1, persona=persona, ports={"gcs_local": None})
    with running(cfg) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        with ground_station(ports) as system:
            tel, act = Telemetry(system), Action(system)
            if persona == "ardupilot":
                tel.set_rate_position(10.0)
                tel.set_rate_in_air(5.0)
                tel.set_rate_health(5.0)
                tel.set_rate_home(1.0)
            assert wait_for(tel.health_all_ok, 15.0), tel.health()
            act.arm()
            act.takeoff()
            assert wait_for(lambda: tel.position().relative_altitude_m > 1.8, 10.0)
            home = ft.call(lambda: ap.flight.home)
            target = ned_to_geodetic(30.0, -20.0, -12.0, home)
            act.goto_location(target.lat_deg, target.lon_deg, target.alt_m, 0.0)

            def there() -> bool:
                pos = ft.call(lambda: ap.state.pos.copy())
                return bool(np.allclose(pos, [30.0, -20.0, -12.0], atol=1.0))

            assert wait_for(there, 30.0), ft.call(lambda: ap.state.pos.copy())
            assert ft.call(lambda: ap.counters["reposition"]) >= 1
