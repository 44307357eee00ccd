"""Packed rehearsal mode: the mission of `test_fleet.py` (which flies it with a process per
companion) flown with all four companions in one process meets the same formation figures,
each companion with its own Zenoh identity (mutual TLS with per-vehicle keys and access
rules, as a fleet always has)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.integration.ports import PortBlock
from tests.integration.processes import ours, stop
from tests.integration.test_fleet import _write

pytestmark = pytest.mark.integration


def _fly(tmp_path: Path, ports: PortBlock, packed: int) -> tuple[dict[str, Any], Path]:
    folder = tmp_path / f"packed{packed}"
    folder.mkdir()
    cfg = _write(folder, ports, "peer", f"pack{packed}")
    out = folder / "out"
    cmd = [sys.executable, "-m", "swarm_tools.cli", "fleet", "--config", str(cfg)]
    proc = subprocess.Popen(
        [*cmd, "--out", str(out), "--packed", str(packed)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        output, _ = proc.communicate(timeout=200)
    finally:
        stop(proc)
    text = output.decode(errors="replace")
    assert proc.returncode == 0, text[-3000:]
    assert "all 4 vehicles arrived" in text
    assert ours(folder) == []
    return json.loads((out / "report" / "metrics.json").read_text()), out / "logs"


def test_a_packed_fleet_flies_the_mission_as_separate_processes_do(
    tmp_path: Path, ports: PortBlock
) -> None:
    m, logs = _fly(tmp_path, ports, packed=4)
    # One process hosted all four companions.
    assert sorted(p.name for p in logs.glob("*.log")) == ["pack0.log", "sim.log"]
    assert "packed: 4 companions" in (logs / "pack0.log").read_text()
    # The figures test_fleet.py asserts of the same mission flown as separate processes.
    assert m["formed"] and m["arrived"] and m["vehicles"] == 4
    assert m["transit_ok"], (m["transit_gap_cv_max"], m["transit_centroid_path_error_max_m"])
    assert m["min_separation_m"] >= 3.0
    assert m["rejected_messages"] == 0
    assert m["loop_ticks"] > 0  # overruns are load, not behaviour: fleet_scale reports them
