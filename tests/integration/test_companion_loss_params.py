"""The pymavlink driver sets each autopilot's companion-loss parameters before it lets the
vehicle arm, and a companion that dies in flight leaves its vehicle doing what was set.

Real UDP to the simulator (both personas), the companion's own driver; no daemon."""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from companion.autopilot.interface import Request
from companion.autopilot.mavlink_driver import MavlinkDriver
from companion.config import AutopilotConfig
from sim_bridge.modes import FlightMode as SimMode
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for

pytestmark = pytest.mark.integration

WANTED = {
    ("px4", "land"): {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 4},
    ("px4", "hold"): {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 5},
    ("ardupilot", "land"): {
        "GUID_TIMEOUT": 1.0, "SYSID_MYGCS": 1, "FS_GCS_TIMEOUT": 3.0, "FS_GCS_ENABLE": 5,
    },
}  # fmt: skip


def _driver(ports: PortBlock, policy: str) -> MavlinkDriver:
    cfg = AutopilotConfig(url=f"udpin:127.0.0.1:{ports.api_remote}", on_companion_loss=policy)
    d = MavlinkDriver(cfg, vehicle=0)
    d.open()
    return d


def _poll_until(d: MavlinkDriver, cond: Callable[[], bool], timeout: float) -> bool:
    """Poll the driver as the daemon does, 20 Hz, until ``cond``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        d.poll()
        if cond():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_parameters_are_set_and_confirmed_before_ready(persona: str, ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona=persona, ready_after=0.5)
    with running(cfg) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        d = _driver(ports, "land")
        try:
            assert _poll_until(d, lambda: d.telemetry.ready, 10.0), d.telemetry.not_ready_because
            got = ft.call(lambda: dict(ap.params))
            for name, value in WANTED[(persona, "land")].items():
                assert got[name] == value, name
            assert d.failsafe is not None and d.failsafe.done
        finally:
            d.close()


def test_readiness_is_refused_until_the_autopilot_takes_them(ports: PortBlock) -> None:
    """An autopilot without COM_OBL_RC_ACT (no PARAM_VALUE comes back): never ready, and
    said why; once it has the parameter, the next round sets it and the vehicle may arm."""
    cfg = fleet_config(ports, vehicles=1, persona="px4", ready_after=0.5)
    with running(cfg) as ft:
        params = ft.fleet.vehicles[0].autopilot.params
        ft.call(lambda: params.pop("COM_OBL_RC_ACT"))
        d = _driver(ports, "land")
        try:
            refused = "did not take COM_OBL_RC_ACT = 4 (no PARAM_VALUE)"
            assert _poll_until(d, lambda: refused in d.telemetry.not_ready_because, 10.0), (
                d.telemetry.not_ready_because
            )
            assert not d.telemetry.ready
            assert ft.call(lambda: params["COM_OF_LOSS_T"]) == 1.0  # the first one was set
            assert _poll_until(d, lambda: not d.telemetry.ready, 1.0)  # and it stays refused
            ft.call(lambda: params.__setitem__("COM_OBL_RC_ACT", 0.0))
            assert _poll_until(d, lambda: d.telemetry.ready, 10.0), d.telemetry.not_ready_because
            assert ft.call(lambda: params["COM_OBL_RC_ACT"]) == 4
            assert d.counters["failsafe_param_refused"] >= 1
        finally:
            d.close()


def _fly_then_die(ft, d: MavlinkDriver, persona: str) -> None:
    """Arm, climb (PX4: offboard, above 3 m; ArduPilot: its own take-off to 5 m), then stop:
    the driver closed, no heartbeat and no setpoint any more, as a killed companion."""
    climb = persona == "px4"
    ap = ft.fleet.vehicles[0].autopilot

    def entered() -> bool:
        t = d.telemetry
        if climb:
            d.send_velocity(0.0, 0.0, -2.0)
        if not t.in_offboard:
            d.request(Request.OFFBOARD)
        elif not t.armed:
            d.request(Request.ARM)
        elif not climb and ap.state.on_ground:
            d.request(Request.TAKEOFF, 5.0)
        if climb:
            return -float(ap.state.pos[2]) > 3.0
        return ap.mode == SimMode.OFFBOARD and -float(ap.state.pos[2]) > 4.5  # take-off done

    assert _poll_until(d, lambda: d.telemetry.ready, 10.0), d.telemetry.not_ready_because
    assert _poll_until(d, entered, 20.0)
    if not climb:  # fly a velocity, so GUID_TIMEOUT has something to stop
        _poll_until(d, lambda: (d.send_velocity(1.0, 0.0, 0.0), False)[1], 1.0)
    d.close()


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_a_killed_companion_leaves_its_vehicle_landing(persona: str, ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona=persona, ready_after=0.5)
    with running(cfg) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        d = _driver(ports, "land")
        _fly_then_die(ft, d, persona)
        died = ft.call(ft.fleet.sim_time)
        assert wait_for(lambda: ap.mode == SimMode.LAND, 8.0), ap.mode
        landed_at = ft.call(ft.fleet.sim_time) - died
        # PX4: COM_OF_LOSS_T (1 s); ArduPilot: FS_GCS_TIMEOUT (3 s) after our last heartbeat
        # (which may be up to 1 s before the end), having stopped at GUID_TIMEOUT (1 s).
        assert landed_at <= (1.5 if persona == "px4" else 3.5), landed_at
        if persona == "ardupilot":
            assert ap.counters["guided_timeout"] >= 1 and ap.counters["gcs_failsafe"] == 1
        assert wait_for(lambda: ap.state.on_ground, 20.0)


def test_hold_policy_keeps_a_px4_hovering(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="px4", ready_after=0.5)
    with running(cfg) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        d = _driver(ports, "hold")
        _fly_then_die(ft, d, "px4")
        assert wait_for(lambda: ap.mode == SimMode.HOLD, 5.0), ap.mode
        time.sleep(2.0)
        assert ap.mode == SimMode.HOLD and ap.state.on_ground is False
        assert ft.call(lambda: ap.params["COM_OBL_RC_ACT"]) == 5
