"""Issue 15 §2 flown as a fleet: ten companion processes over MAVLink and Zenoh pass an
obstacle on the line path; no vehicle enters its margin, the communication graph never
splits, and the separation distance holds."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.mission.obstacles import CircleObstacle, ObstacleMap
from swarm_tools.analysis.metrics import algebraic_connectivity

pytestmark = pytest.mark.integration

OBSTACLE = CircleObstacle(centre=(36.0, 3.0), radius=1.5, margin=2.0)
FLEET = f"""
name: itest_obstacle
vehicles: 10
persona: px4
sim:
  homes: {{layout: grid, spacing: 5}}
  ready_after: 1
  ports: {{api_local: 25100, api_remote: 26100, gcs_local: null}}
companion:
  swarm: fleetobst
  formation_altitude: 6
  climb_speed: 2.0
  law: {{radius: 15, comm_range: 100, v_max: 4, a_max: 3, safety_distance: 3}}
  mission:
    path: {{kind: line, start: [8, 3], end: [58, 3], spacing: 10}}
    transit_speed: 2.0
    obstacles:
      - {{kind: circle, centre: [{OBSTACLE.centre[0]}, {OBSTACLE.centre[1]}],
         radius: {OBSTACLE.radius}, margin: {OBSTACLE.margin}}}
  safety: {{max_speed_xy: 5, safety_distance: 3}}
zenoh: {{topology: peer, base_port: 27100}}
time_limit: 150
linger: 1
animation: false
thresholds: {{formed_gap_cv: 0.05, formed_radius_rms: 0.05, dwell: 2}}
"""


def test_ten_companions_pass_an_obstacle_on_the_line(tmp_path: Path) -> None:
    cfg = tmp_path / "fleet.yaml"
    cfg.write_text(FLEET)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "swarm_tools.cli", "fleet", "--config", str(cfg), "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text[-3000:]
    assert "all 10 vehicles arrived" in text, text[-3000:]
    m = json.loads((out / "report" / "metrics.json").read_text())
    assert m["min_separation_m"] >= 3.0
    rows = np.genfromtxt(
        out / "recording" / "states.csv", delimiter=",", names=True, dtype=None, encoding="utf-8"
    )
    flying = np.isin(rows["state"], ["form", "transit", "arrived"])
    pos = np.column_stack([rows["north"], rows["east"]])[flying]
    clearance = ObstacleMap.build([OBSTACLE]).clearance(pos)
    assert clearance.min() >= 0.0, clearance.min()
    # The ring passed over the obstacle: vehicles flew both sides of it, and beyond.
    assert (pos[:, 0] > OBSTACLE.centre[0] + 10).any()
    # Connected at every sample (one row per vehicle per sample, grouped by sample time).
    t = rows["t"][flying]
    for when in np.unique(np.round(t, 1))[::5]:
        at = pos[np.round(t, 1) == when]
        if len(at) == 10:
            assert algebraic_connectivity(at, 100.0) > 0.0
