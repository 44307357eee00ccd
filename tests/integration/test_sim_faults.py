"""Fault injection (run time and scheduled) and the wire tap's timestamps and rates."""

from __future__ import annotations

import itertools
import json
import socket
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim_bridge.control import request as control_request
from sim_bridge.control import write_token_file
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import (
    client,
    command,
    fleet_config,
    recv,
    running,
    send_velocity,
    stream_velocity,
    wait_for,
)

pytestmark = pytest.mark.integration


def _raw(port: int, data: bytes) -> dict:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(3.0)
        s.sendto(data, ("127.0.0.1", port))
        return json.loads(s.recv(65536))


def _airborne(ft, gcs, height: float = 5.0) -> None:
    ap = ft.fleet.vehicles[0].autopilot
    assert recv(gcs, "HEARTBEAT", 5.0) is not None
    assert wait_for(lambda: ap.ready, 5.0)
    send_velocity(gcs, 1, 0, 0, 0)
    assert command(gcs, 1, 176, 1, 6, 0) == mav.MAV_RESULT_ACCEPTED
    assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
    stream_velocity(gcs, 1, (0, 0, -3.0), 8.0, until=lambda: ap.state.pos[2] < -height)


def test_runtime_faults_through_the_control_port(ports: PortBlock, tmp_path: Path) -> None:
    token_file = tmp_path / "control.token"
    token = write_token_file(token_file)

    def _control(port: int, req: dict) -> dict:
        return control_request(port, token, req)

    cfg = fleet_config(
        ports, vehicles=1, persona="px4", control_port=ports.control, control_token=token_file
    )
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        # Without the run's token nothing is done, garbage included; each refusal is counted.
        no_token = json.dumps({"vehicle": 0, "fault": "motor_failure"}).encode()
        assert _raw(ports.control, no_token)["ok"] is False
        wrong = json.dumps({"vehicle": 0, "fault": "motor_failure", "token": "0" * 32})
        assert _raw(ports.control, wrong.encode())["ok"] is False
        for junk in (b"\xff\xfe", b"[1, 2]", b"null", b"{" * 5000):
            assert _raw(ports.control, junk)["ok"] is False
        assert not ap.faults.motor_failed
        assert _control(ports.control, {"status": True})["control_refused"] == 6
        _airborne(ft, gcs)
        # Telemetry freeze: heartbeats go on, position stops.
        assert _control(ports.control, {"vehicle": 0, "fault": "telemetry_freeze", "on": True})[
            "ok"
        ]
        recv(gcs, "HEARTBEAT", 2.0)  # drain what was in flight
        assert recv(gcs, "LOCAL_POSITION_NED", 1.0) is None
        assert recv(gcs, "HEARTBEAT", 2.0) is not None
        assert _control(ports.control, {"vehicle": 0, "fault": "telemetry_freeze", "on": False})[
            "ok"
        ]
        assert recv(gcs, "LOCAL_POSITION_NED", 2.0) is not None
        # GPS loss in the air: failsafe to LAND, health bit cleared.
        assert _control(ports.control, {"vehicle": 0, "fault": "gps_loss"})["ok"]
        hb = recv(gcs, "HEARTBEAT", 3.0, lambda m: m.custom_mode == 100925440)
        assert hb is not None and hb.system_status == mav.MAV_STATE_CRITICAL
        st = recv(gcs, "SYS_STATUS", 2.0)
        assert not st.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_GPS
        assert wait_for(lambda: ap.state.on_ground, 15.0)
        status = _control(ports.control, {"status": True})
        assert status["ok"] and status["mode"] == ["land"]
        assert _control(ports.control, {"vehicle": 0, "fault": "no_such_fault"})["ok"] is False


def test_motor_failure_makes_it_fall_and_disarm(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="ardupilot", ready_after=1.0)
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        assert wait_for(lambda: ap.ready, 5.0)
        assert command(gcs, 1, 176, 1, 4, 0) == mav.MAV_RESULT_ACCEPTED
        assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
        assert command(gcs, 1, 22, 0, 0, 0, 0, 0, 0, 10.0) == mav.MAV_RESULT_ACCEPTED
        assert wait_for(lambda: ap.state.pos[2] < -8.0, 10.0)
        ft.call(lambda: ft.fleet.inject(0, "motor_failure", True))
        assert wait_for(lambda: not ap.armed, 1.0)
        fell = wait_for(lambda: ap.state.on_ground, 5.0)  # 10 m in free fall: about 1.4 s
        assert fell
        assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_FAILED  # cannot re-arm with a dead motor


def test_scheduled_reboot_and_link_loss(ports: PortBlock) -> None:
    cfg = fleet_config(
        ports,
        vehicles=1,
        persona="px4",
        reboot_time=2.0,
        faults=[
            {"vehicle": 0, "kind": "reboot", "at": 2.0},
            {"vehicle": 0, "kind": "link_loss", "at": 6.0, "duration": 1.5, "value": 1.0},
        ],
    )
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        heard = []
        while ft.call(ft.fleet.sim_time) < 9.0:
            if recv(gcs, "HEARTBEAT", 0.5) is not None:
                heard.append(ft.call(ft.fleet.sim_time))
        # The autopilot itself is silent for the reboot (timed at the source, simulated time).
        sent = [r.sim_time for r in ft.fleet.tap.records(0, "out", "HEARTBEAT", "api")]
        longest, at = max((b - a, a) for a, b in itertools.pairwise(sent))
        assert longest >= 2.0 and 1.0 <= at <= 2.0
        # During the link loss it goes on sending, but nothing reaches the client.
        assert not any(6.1 <= t <= 7.4 for t in heard)
        assert any(t > 7.6 for t in heard)
        ap = ft.fleet.vehicles[0].autopilot
        assert ap.counters["link_out_dropped"] >= 1
        assert wait_for(lambda: ap.ready, 5.0)  # ready again, after ready_after from the reboot


def test_wire_tap_records_every_message_with_rates(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="px4")
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        start = ft.call(ft.fleet.sim_time)
        sent = stream_velocity(gcs, 1, (0, 0, 0), 3.0, count=True)
        tap = ft.fleet.tap
        assert wait_for(
            lambda: len(tap.records(0, "in", "SET_POSITION_TARGET_LOCAL_NED")) == sent, 2.0
        )
        end = ft.call(ft.fleet.sim_time)
        assert tap.rate("HEARTBEAT", 0, "out", start, end, link="api") == pytest.approx(
            1.0, abs=0.5
        )
        assert tap.rate("GLOBAL_POSITION_INT", 0, "out", start, end, link="api") == pytest.approx(
            50, abs=3
        )
        assert tap.rate("LOCAL_POSITION_NED", 0, "out", start, end, link="api") == pytest.approx(
            30, abs=3
        )
        assert tap.rate("GLOBAL_POSITION_INT", 0, "out", start, end, link="gcs") == pytest.approx(
            5, abs=1.5
        )
        first = tap.records(vehicle=0, direction="out", msg_type="HEARTBEAT")[0]
        assert first.msg.autopilot == mav.MAV_AUTOPILOT_PX4 and first.msg.get_srcComponent() == 1
