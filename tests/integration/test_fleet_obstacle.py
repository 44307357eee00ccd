"""Obstacles flown as a fleet (issue 15 §2): ten companion processes over MAVLink and Zenoh
form the 15 m ring and pass a disc on the line path (`config/fleet_obstacle.yaml`), every
vehicle arriving; never inside the margin, never closer than the safety distance, the
communication graph connected throughout.

The disc is flown *sensed* (off the map, ``sensed: true``, a vehicle knows it within
``SENSING_RANGE`` of its margin or once a neighbour shares it on ``sensed/<id>``), so the
flight also shows every vehicle came to know it, as the operator station heard it. The
known-map case of the same config is covered offline by
``tests/unit/test_obstacles.py::test_ten_vehicles_pass_the_fleet_obstacle_as_fast_as_the_free_path``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from companion.mission.obstacles import CircleObstacle, ObstacleMap
from tests.integration.ports import PortBlock
from tests.integration.processes import ours, swarm

pytestmark = pytest.mark.integration

CONFIG = Path(__file__).resolve().parents[2] / "config" / "fleet_obstacle.yaml"
SENSING_RANGE = 8.0  # m: learnt on the way (offline at ~9.5 s), well above the braking 3.1 m


def _fleet_file(tmp_path: Path, ports: PortBlock) -> tuple[Path, dict[str, Any]]:
    cfg = yaml.safe_load(CONFIG.read_text())
    cfg["sim"]["ports"] = {
        "api_local": ports.api_local, "api_remote": ports.api_remote, "gcs_local": None,
    }  # fmt: skip
    cfg["zenoh"] = {**cfg["zenoh"], "base_port": ports.zenoh, "keys": str(tmp_path / "keys")}
    # The shipped 150 s: since a vehicle an obstacle deflects no longer holds progress the
    # mission takes ~39 s (it stood 22-70 s over the disc before); the test asks arrival.
    cfg.update(linger=1, animation=False, time_limit=150)
    mission = cfg["companion"]["mission"]
    mission["obstacles"] = [{**o, "sensed": True} for o in mission["obstacles"]]
    mission["sensing"] = {"range": SENSING_RANGE}
    path = tmp_path / "fleet_obstacle.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path, cfg


@pytest.mark.timeout(300)
def test_ten_vehicles_sense_the_obstacle_on_the_line_pass_it_and_arrive(
    tmp_path: Path, ports: PortBlock, reap: list[Any]
) -> None:
    path, cfg = _fleet_file(tmp_path, ports)
    out = tmp_path / "out"
    proc = swarm("fleet", "--config", str(path), "--out", str(out))
    reap.append(proc)
    output, _ = proc.communicate(timeout=240)
    text = output.decode(errors="replace")
    assert "all 10 vehicles arrived" in text, text[-3000:]
    m = json.loads((out / "report" / "metrics.json").read_text())
    assert m["arrived"] and m["vehicles"] == 10
    assert m["min_separation_m"] >= cfg["companion"]["safety"]["safety_distance"], m
    assert m["lambda2_min"] > 0, m  # never partitioned
    # Every vehicle came to know the sensed disc (heard sharing it on sensed/<id>).
    (disc,) = m["sensed_obstacles"]
    assert disc["known_by"] == 10 and disc["all_known_s"] < m["arrival_time_s"], disc
    assert disc["first_by"] is not None, disc
    # Never inside the margin: every sample of a vehicle up at the formation altitude.
    states = np.genfromtxt(
        out / "recording" / "states.csv", delimiter=",", names=True, dtype=None, encoding="utf-8"
    )
    flying = states[-states["down"] > 2.0]
    obstacles = ObstacleMap.build(
        [CircleObstacle.model_validate(o) for o in cfg["companion"]["mission"]["obstacles"]]
    )
    clearance = obstacles.clearance(np.column_stack([flying["north"], flying["east"]]))
    assert len(flying) > 1000 and clearance.min() >= 0.0, clearance.min()
    assert ours(tmp_path) == []
