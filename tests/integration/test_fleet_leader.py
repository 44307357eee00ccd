"""Leader mode end to end (issue 15 §1): four companions over MAVLink and Zenoh follow
vehicle 0; its companion is killed in transit and not restarted; the others elect
vehicle 1 (the monitor shows it as ``L``), go on and arrive, never closer than the safety
distance."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm_tools import monitor
from tests.integration.fleet_files import fleet_file
from tests.integration.ports import PortBlock
from tests.integration.processes import ours
from tests.integration.sim_helpers import wait_for

pytestmark = pytest.mark.integration


def _write(tmp_path: Path, ports: PortBlock) -> Path:
    return fleet_file(
        tmp_path,
        ports,
        "leader",
        companion={
            "law": {"radius": 12},
            "mission": {
                "path": {"end": [43, 3]},
                "guidance": "leader",
                "leader": {"id": 0, "lost_after": 1.5},
            },
            # The dead leader's vehicle holds where it was (PX4's offboard-loss hold): a small
            # keep-out, so the ring of three re-forms beside it.
            "silent_vehicles": {"coast": 0.5, "drift": 0.05, "max_margin": 2},
        },
        restart={"policy": "no"},
        time_limit=70,
    )


def _roles(cfg: Path) -> dict[str, str]:
    view = subprocess.run(
        [sys.executable, "-m", "swarm_tools.cli", "monitor", "--config", str(cfg), "--once",
         "--wait", "2"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    rows = [line.split(maxsplit=len(monitor.NAMES) - 1) for line in view.stdout.splitlines()[3:]]
    cells = [dict(zip(monitor.NAMES, r, strict=False)) for r in rows if r and r[0].isdigit()]
    return {c["id"]: c.get("role", "?") for c in cells}


def test_the_leader_is_killed_in_transit_and_the_swarm_elects_another_and_arrives(
    tmp_path: Path, reap: list[subprocess.Popen[bytes]], ports: PortBlock
) -> None:
    cfg = _write(tmp_path, ports)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarm_tools.cli", "fleet", "--config", str(cfg), "--out",
         str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    reap.append(proc)
    states = out / "recording" / "states.csv"
    assert wait_for(lambda: states.exists() and ",transit" in states.read_text(), 120.0)
    before = _roles(cfg)
    assert before.get("0") == "L" and before.get("1", "").startswith("F"), before
    victims = ours(tmp_path, "--vehicle-id 0")
    assert len(victims) == 1, victims
    os.kill(victims[0], signal.SIGKILL)
    assert wait_for(lambda: _roles(cfg).get("1") == "L", 30.0)
    output, _ = proc.communicate(timeout=150)
    text = output.decode(errors="replace")
    assert "3 of 4 vehicles arrived" in text, text[-3000:]
    rec = np.genfromtxt(states, delimiter=",", names=True, dtype=None, encoding="utf-8")
    for v in (1, 2, 3):
        assert "arrived" in set(rec["state"][rec["vehicle"] == v]), v
    m = json.loads((out / "report" / "metrics.json").read_text())
    assert m["min_separation_m"] >= 3.0 - 0.2, m["min_separation_m"]
