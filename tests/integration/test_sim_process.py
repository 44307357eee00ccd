"""`swarm sim` as a real process, and the ArduPilot-style TCP endpoint."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from tests.integration.ports import PortBlock
from tests.integration.processes import lines_until, port_free
from tests.integration.sim_helpers import fleet_config, recv, running

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_swarm_sim_prints_ready_and_shuts_down_cleanly(
    tmp_path: Path, sig: int, ports: PortBlock
) -> None:
    p = ports
    cfg = tmp_path / "fleet.yaml"
    cfg.write_text(
        f"vehicles: 3\npersona: px4\nready_after: 0.5\n"
        f"ports: {{api_local: {p.api_local}, api_remote: {p.api_remote}, gcs_local: {p.gcs_local}, "
        f"gcs_remote: {p.gcs_remote}, tcp: {p.tcp}}}\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarm_tools.cli", "sim", "--config", str(cfg)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert proc.stdout is not None
        lines = lines_until(proc.stdout, lambda line: "ready" in line, 30.0)
        assert any("all 3 vehicle(s) ready" in ln for ln in lines), lines
        assert not port_free(socket.SOCK_DGRAM, p.api_local)  # bound while running
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=15)
        assert proc.returncode == 0, out
        assert "all sockets closed" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    for port in (p.api_local, p.api_local + 2, p.gcs_local, p.gcs_local + 2):
        assert port_free(socket.SOCK_DGRAM, port), port
    for port in (p.tcp, p.tcp + 20):
        assert port_free(socket.SOCK_STREAM, port), port


def test_ardupilot_tcp_endpoint_streams_only_when_asked(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=2, persona="ardupilot", ports={"tcp": ports.tcp})
    with running(cfg) as ft:
        conn = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{ports.tcp + 10}",
            source_system=245,
            source_component=190,
            dialect="ardupilotmega",
        )
        try:
            hb = recv(conn, "HEARTBEAT", 5.0)
            assert hb is not None and hb.get_srcSystem() == 2  # vehicle 1 serves 5760-style +10
            assert recv(conn, "GLOBAL_POSITION_INT", 1.5) is None  # nothing until asked
            conn.mav.request_data_stream_send(2, 1, mav.MAV_DATA_STREAM_POSITION, 10, 1)
            assert recv(conn, "GLOBAL_POSITION_INT", 3.0) is not None
            assert len(ft.fleet.vehicles[1].autopilot.links) == 3  # api, gcs and this client
        finally:
            conn.close()
        assert wait_links(ft, 2)  # the client's link goes away with it


def wait_links(ft, count: int) -> bool:
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        if ft.call(lambda: len(ft.fleet.vehicles[1].autopilot.links)) == count:
            return True
        time.sleep(0.05)
    return False
