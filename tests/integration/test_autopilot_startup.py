"""A real autopilot's start-up: GPS fixed first, arming refused (with its reason) until the
position estimate is ready; and both drivers wait for its own pre-arm state, then fly
ArduPilot, hearing what it says."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import client, drain, fleet_config, recv, running, wait_for
from tests.integration.test_companion_fleet import COMPANION, launch, stop_all

pytestmark = pytest.mark.integration

PREARM = mav.MAV_SYS_STATUS_PREARM_CHECK
GPS = mav.MAV_SYS_STATUS_SENSOR_GPS


def _arm_with_text(gcs: Any) -> tuple[int | None, str | None]:
    """ARM_DISARM(1): the ACK's result and the STATUSTEXT sent with it (None if none)."""
    drain(gcs)
    gcs.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    result, text, chunks = None, None, ""
    for _ in range(10):
        m = recv(gcs, ["COMMAND_ACK", "STATUSTEXT"], 0.3)
        if m is not None and m.get_type() == "STATUSTEXT":
            chunks += m.text  # a long text comes in chunks, the last one shorter
            text = chunks if m.id == 0 or len(m.text.encode()) < 50 else None
        elif m is not None and m.command == 400:
            result = int(m.result)
        if result is not None and text is not None:
            break
    return result, text


@pytest.mark.parametrize(
    ("persona", "refused", "words"),
    [
        ("ardupilot", mav.MAV_RESULT_FAILED, "PreArm: Need Position Estimate"),
        (
            "px4",
            mav.MAV_RESULT_TEMPORARILY_REJECTED,
            "Arming denied: Resolve system health failures first",
        ),
    ],
)
def test_gps_fix_first_then_the_estimate_arming_refused_until_then(
    persona: str, refused: int, words: str, ports: PortBlock
) -> None:
    cfg = fleet_config(
        ports, vehicles=1, persona=persona, ready_after=4.0, ports={"gcs_local": None}
    )
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        if persona == "ardupilot":  # it streams only what is asked for
            gcs.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 4, 1)
        # GPS fixed and healthy, while the pre-arm bit is still unhealthy: EKF settling.
        fix = recv(gcs, "GPS_RAW_INT", 5.0, lambda m: m.fix_type == 3)
        assert fix is not None
        status = recv(gcs, "SYS_STATUS", 2.0)
        assert status is not None and not ap.ready
        assert status.onboard_control_sensors_health & GPS
        assert not status.onboard_control_sensors_health & PREARM
        assert status.onboard_control_sensors_present & PREARM
        assert _arm_with_text(gcs) == (refused, words)
        # Once the estimate is ready: the bit is healthy and arming is accepted.
        assert wait_for(lambda: ap.ready, 5.0)
        healthy = recv(gcs, "SYS_STATUS", 3.0, lambda m: m.onboard_control_sensors_health & PREARM)
        assert healthy is not None
        assert _arm_with_text(gcs)[0] == mav.MAV_RESULT_ACCEPTED
        armed = recv(gcs, "SYS_STATUS", 3.0)
        assert armed is not None and armed.onboard_control_sensors_health & PREARM  # armed


def _states(logs: list[Path]) -> list[str]:
    out = []
    for p in logs:
        lines = p.read_text().splitlines() if p.exists() else []
        out.append(json.loads(lines[-2])["state"] if len(lines) > 1 else "none")
    return out


@pytest.mark.parametrize("driver", ["pymavlink", "mavsdk"])
def test_both_drivers_wait_for_ardupilots_estimate_then_fly(
    driver: str, tmp_path: Path, ports: PortBlock
) -> None:
    """One companion flies a simulated ArduCopter that has a GPS fix 6 s before its
    position estimate: it arms only once the pre-arm bit is healthy (never refused),
    logs what the autopilot says, and climbs to the formation altitude in GUIDED."""
    cfg_file = tmp_path / "companion.yaml"
    text = COMPANION.replace("swarm: itest", f"swarm: start{driver}").replace(
        "formation_altitude: 8", "formation_altitude: 5"
    )
    tlog = tmp_path / "vehicle0.tlog"
    text += f"autopilot: {{driver: {driver}, tlog: {tlog}}}\n"
    cfg_file.write_text(text)
    fleet = fleet_config(
        ports, vehicles=1, persona="ardupilot", ready_after=10.0, ports={"gcs_local": None}
    )
    with running(fleet) as ft, contextlib.ExitStack() as files:
        ap = ft.fleet.vehicles[0].autopilot
        settings = ap.flight.settings
        # The estimate waits until the companion has heard it settling (a companion's start
        # took 16 s on a loaded machine: a fixed 10 s would have been over before it listened).
        ft.call(lambda: setattr(settings, "ready_after", 1e9))
        procs, logs = launch(1, ports, cfg_file, tmp_path, files, secure=False)

        def settling() -> list[Any]:
            """SYS_STATUS sent to the companion: GPS fixed and healthy, pre-arm bit not."""
            told = ft.call(
                lambda: ft.fleet.tap.records(vehicle=0, direction="out", msg_type="SYS_STATUS")
            )
            return [
                r for r in told
                if r.msg.onboard_control_sensors_health & GPS
                and not r.msg.onboard_control_sensors_health & PREARM
            ]  # fmt: skip

        try:
            up = ("wait_ready", "ready", "climb")  # the companion is up and listening
            assert wait_for(lambda: _states(logs)[0] in up, 20.0), _states(logs)
            assert wait_for(lambda: len(settling()) >= 3, 20.0)
            ft.call(lambda: ap.statustext("PreArm: Need Position Estimate", 2))
            ready_at = ft.call(ft.fleet.sim_time) + 2.0
            ft.call(lambda: setattr(settings, "ready_after", ready_at - ap.flight.boot_time))
            # Alone, it forms no ring: FORM is reached at the formation altitude.
            flying = ("form", "transit")
            assert wait_for(lambda: _states(logs)[0] in flying, 60.0), _states(logs)
            assert -ap.state.pos[2] > 4.0
            arms = ft.fleet.tap.records(vehicle=0, direction="in", msg_type="COMMAND_LONG")
            arms = [r for r in arms if r.msg.command == 400 and r.msg.param1 == 1]
            assert arms and arms[0].sim_time >= ready_at  # not before the estimate
            acks = ft.fleet.tap.records(vehicle=0, direction="out", msg_type="COMMAND_ACK")
            assert all(r.msg.result == 0 for r in acks if r.msg.command == 400)  # never refused
            # It was told: the GPS fixed and healthy, the pre-arm bit not, for a while.
            told = settling()
            assert told and told[-1].sim_time < ready_at <= arms[0].sim_time
            assert ap.persona.custom_mode(ap.mode) == 4  # GUIDED (its take-off, or after)
        finally:
            stop_all(procs)
        log = (tmp_path / "c0.log").read_text()
        assert "says: PreArm: Need Position Estimate" in log, log[-2000:]
        # Either driver's tlog has both directions: the autopilot's and our arm command.
        got: set[tuple[int, str]] = set()
        tl = mavutil.mavlink_connection(str(tlog))
        while (m := tl.recv_match()) is not None:
            arm = m.get_type() == "COMMAND_LONG" and m.command == 400
            got.add((m.get_srcComponent(), "arm" if arm else m.get_type()))
        assert {(1, "HEARTBEAT"), (1, "SYS_STATUS"), (191, "HEARTBEAT"), (191, "arm")} <= got
