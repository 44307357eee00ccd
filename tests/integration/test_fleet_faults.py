"""Faults a real swarm meets, end to end: a companion killed in flight is restarted by
`swarm fleet` (events.csv and the report say so); a busy port stops `swarm sim` and
`swarm fleet` at once, named, with exit status 2 and no traceback."""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from tests.integration.fleet_files import fleet_file
from tests.integration.ports import PortBlock
from tests.integration.processes import ours, swarm
from tests.integration.sim_helpers import wait_for

pytestmark = pytest.mark.integration


def _write(tmp_path: Path, ports: PortBlock, topology: str, time_limit: float = 60) -> Path:
    return fleet_file(
        tmp_path,
        ports,
        "faults",
        vehicles=3,
        companion={"law": {"radius": 8}, "mission": {"path": {"end": [23, 3]}}},
        zenoh={"topology": topology},
        restart={"policy": "on-failure", "max": 3, "window": 60, "delay": 0.5, "max_delay": 2},
        time_limit=time_limit,
    )


def _events(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_companion_killed_twice_in_flight_rejoins_and_the_mission_completes(
    tmp_path: Path, reap: list[subprocess.Popen[bytes]], ports: PortBlock
) -> None:
    cfg = _write(tmp_path, ports, "router", time_limit=45)
    out = tmp_path / "out"
    proc = swarm("fleet", "--config", str(cfg), "--out", str(out))
    reap.append(proc)
    states = out / "recording" / "states.csv"
    assert wait_for(lambda: states.exists() and ",form" in states.read_text(), 90.0)
    victims = ours(tmp_path, "--vehicle-id 1")
    assert len(victims) == 1, victims
    os.kill(victims[0], signal.SIGKILL)
    events = out / "recording" / "events.csv"

    def restarted() -> bool:
        kinds = {(e["vehicle"], e["state"]) for e in _events(events)}
        return {("1", "died"), ("1", "restarted")} <= kinds

    assert wait_for(restarted, 10.0)
    new = ours(tmp_path, "--vehicle-id 1")
    assert len(new) == 1 and new[0] != victims[0]
    time.sleep(3.0)  # it rejoins the flying swarm; then it dies a second time
    os.kill(new[0], signal.SIGKILL)
    assert wait_for(lambda: sum(e["state"] == "restarted" for e in _events(events)) == 2, 15.0)
    output, _ = proc.communicate(timeout=90)
    text = output.decode(errors="replace")
    # The mission completes: every vehicle arrived, the twice-killed one too. (The exit
    # status also asks the report's formed test, which two early kills may fail.)
    assert "all 3 vehicles arrived" in text and "arrived True" in text, text[-3000:]
    assert proc.returncode in (0, 1), text[-3000:]
    assert "companion1 died: killed by SIGKILL (-9)" in text
    assert "companion1 restarted" in text
    died = [e for e in _events(events) if e["state"] == "died"]
    assert [e["vehicle"] for e in died] == ["1", "1"] and "SIGKILL" in died[0]["reason"]
    report = (out / "report" / "report.md").read_text()
    assert "## Faults" in report and "| 1 | died | killed by SIGKILL (-9)" in report
    assert "| 1 | restarted |" in report
    assert ours(tmp_path) == []


def _quick(proc: subprocess.Popen[bytes]) -> str:
    """What ``proc`` printed. It must end well before a launcher that waits for readiness
    would give up (120 s, as it did before the ports were checked first); the margin is wide
    because an interpreter's start alone took 16 s on this machine under load."""
    output, _ = proc.communicate(timeout=60.0)
    return output.decode(errors="replace")


def test_swarm_sim_names_a_busy_port_and_exits_2(
    tmp_path: Path, reap: list[subprocess.Popen[bytes]], ports: PortBlock
) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", ports.api_local + 2))
        sim = tmp_path / "sim.yaml"
        links = f"{{api_local: {ports.api_local}, api_remote: {ports.api_remote}, gcs_local: null}}"
        sim.write_text(f"vehicles: 3\nports: {links}\n")
        proc = swarm("sim", "--config", str(sim))
        reap.append(proc)
        text = _quick(proc)
    assert proc.returncode == 2, text
    assert f"127.0.0.1:{ports.api_local + 2}" in text and "vehicle 2" in text
    assert "Traceback" not in text and "stopped" not in text
    assert len(text.strip().splitlines()) == 1, text


@pytest.mark.parametrize(
    ("kind", "use", "offset", "names"),
    [
        (socket.SOCK_STREAM, "zenoh", 2, "companion1 Zenoh listen"),  # peer i listens at +1+i
        (socket.SOCK_DGRAM, "api_remote", 1, "companion1 MAVLink"),
        (socket.SOCK_DGRAM, "api_local", 0, "simulator, vehicle 0 API link"),
    ],
)
def test_swarm_fleet_names_a_busy_port_before_starting_anything(
    tmp_path: Path,
    reap: list[subprocess.Popen[bytes]],
    ports: PortBlock,
    kind: int,
    use: str,
    offset: int,
    names: str,
) -> None:
    port = getattr(ports, use) + offset
    cfg = _write(tmp_path, ports, "peer")
    out = tmp_path / "out"
    with socket.socket(socket.AF_INET, kind) as busy:
        busy.bind(("127.0.0.1", port))
        if kind == socket.SOCK_STREAM:
            busy.listen()
        proc = swarm("fleet", "--config", str(cfg), "--out", str(out))
        reap.append(proc)
        text = _quick(proc)
    assert proc.returncode == 2, text
    assert f"127.0.0.1:{port} ({names})" in text
    assert "Traceback" not in text and len(text.strip().splitlines()) == 1, text
    assert not out.exists()  # nothing was started
