"""`swarm sim --workers 2`: real worker processes a MAVLink client cannot tell apart."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim_bridge.control import TOKEN_NAME, ensure_token_file, read_token_file
from sim_bridge.control import request as control_request
from tests.integration.ports import PortBlock
from tests.integration.processes import lines_until, port_free
from tests.integration.sim_helpers import client, command, recv, send_velocity

pytestmark = pytest.mark.integration


def _start(tmp_path: Path, p: PortBlock) -> tuple[subprocess.Popen[str], list[str]]:
    """Four vehicles on two workers; returns once all are ready, with the lines so far."""
    cfg = tmp_path / "fleet.yaml"
    ensure_token_file(tmp_path / TOKEN_NAME)
    cfg.write_text(
        f"vehicles: 4\npersona: px4\nready_after: 0.5\nworkers: 2\ncontrol_port: {p.control}\n"
        f"control_token: '{tmp_path / TOKEN_NAME}'\n"
        f"ports: {{api_local: {p.api_local}, api_remote: {p.api_remote}, gcs_local: {p.gcs_local}, "
        f"gcs_remote: {p.gcs_remote}}}\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarm_tools.cli", "sim", "--config", str(cfg)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    lines = lines_until(proc.stdout, lambda line: "all 4 vehicle(s) ready" in line, 30.0)
    if not any(line.startswith("sim: all 4 vehicle(s) ready") for line in lines):
        proc.kill()  # never leave it behind, even when it did not start
        proc.wait(5)
        raise AssertionError(f"the sharded simulator did not get ready: {lines}")
    return proc, lines


def _control(port: int, request: dict[str, Any], tmp_path: Path) -> dict[str, Any]:
    return control_request(port, read_token_file(tmp_path / TOKEN_NAME), request, 5.0)


def _ports_free(p: PortBlock) -> bool:
    udp = [p.api_local + i for i in range(4)] + [p.gcs_local + i for i in range(4)] + [p.control]
    return all(port_free(socket.SOCK_DGRAM, port) for port in udp)


def test_two_workers_answer_arm_and_stop_on_sigterm(tmp_path: Path, ports: PortBlock) -> None:
    proc, lines = _start(tmp_path, ports)
    try:
        assert sum("running (pid" in line for line in lines) == 2, lines
        for i in (0, 3):  # one vehicle on each worker
            with client(ports.api_remote + i) as conn:
                hb = recv(conn, "HEARTBEAT", 5.0)
                assert hb is not None and hb.get_srcSystem() == i + 1
        with client(ports.api_remote + 3) as conn:  # vehicle 3 lives on worker 1
            assert recv(conn, "HEARTBEAT", 5.0) is not None
            send_velocity(conn, 4, 0, 0, 0)
            assert command(conn, 4, 176, 1, 6, 0) == mav.MAV_RESULT_ACCEPTED
            assert command(conn, 4, 400, 1) == mav.MAV_RESULT_ACCEPTED
            assert control_request(ports.control, "wrong", {"status": True})["ok"] is False
            status = _control(ports.control, {"status": True}, tmp_path)
            assert status["ok"] and status["armed"] == [False, False, False, True], status
            assert status["control_refused"] == 1
            assert len(status["workers"]) == 2
        assert _control(ports.control, {"vehicle": 1, "fault": "gps_loss"}, tmp_path)["ok"]
        assert _control(ports.control, {"vehicle": 9, "fault": "gps_loss"}, tmp_path)["ok"] is False
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=15)
        assert proc.returncode == 0, out
        assert "vehicle 1: fault gps_loss on" in out and "all sockets closed" in out
        assert out.count("started late") == 2, out  # each worker's summary
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert _ports_free(ports)


def test_a_worker_that_dies_stops_the_fleet_non_zero(tmp_path: Path, ports: PortBlock) -> None:
    proc, lines = _start(tmp_path, ports)
    try:
        pids = [int(m[1]) for line in lines if (m := re.search(r"w1 .*\(pid (\d+)\)", line))]
        assert len(pids) == 1, lines
        os.kill(pids[0], signal.SIGKILL)
        out, _ = proc.communicate(timeout=15)
        assert proc.returncode == 1, out
        assert "worker w1 v2-3 ended (exit status -9)" in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert _ports_free(ports)
