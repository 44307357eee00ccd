"""`swarm formation` as a real process: outputs, units, plots, and config errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

SMALL = """
mode: distributed
n: 6
dt: 0.5
seeds: 2
max_time: 200
distributed: {radius: 20, comm_range: 100, v_max: 5, a_max: 3, safety_distance: 2}
comms: {update_rate: 4, delay: 0.25, loss: 0.1}
start: {size: 20, offset: [-10, -10], min_spacing: 3}
missions:
  line: {path: {kind: line, start: [0, 0], end: [60, 0], spacing: 10}, transit_speed: 2}
thresholds: {dwell: 3}
"""


def _swarm(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "swarm_tools.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_formation_writes_metrics_with_units_and_plots(tmp_path: Path) -> None:
    cfg = tmp_path / "small.yaml"
    cfg.write_text(SMALL)
    out = tmp_path / "out"
    proc = _swarm("formation", "--config", str(cfg), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    line = metrics["missions"]["line"]
    assert len(line["runs"]) == 2
    agg = line["aggregate"]
    assert agg["formed_fraction"] == 1.0
    for key in (
        "time_to_form_s",
        "tstar_s",
        "form_ratio",
        "min_separation_m",
        "transit_gap_cv_max",
        "transit_centroid_path_error_max_m",
        "lambda2_min",
    ):
        assert set(agg[key]) >= {"median", "p95", "worst"}, key
    assert agg["min_separation_m"]["worst"] >= 2.0  # never below the safety distance
    for name in (
        "formation.png",
        "trajectories_line.png",
        "waypoint_times.png",
        "shape_line.png",
        "line/form_ratio_hist.png",
    ):
        assert (out / name).stat().st_size > 1000, name


def test_paper_mode_override_runs(tmp_path: Path) -> None:
    cfg = tmp_path / "small.yaml"
    small = SMALL.replace("seeds: 2", "seeds: 1").replace("max_time: 200", "max_time: 20")
    cfg.write_text(small + "paper_min_steps: 0\n")  # paper mode's 20,000-step floor: off
    proc = _swarm(
        "formation",
        "--config",
        str(cfg),
        "--mode",
        "paper",
        "--no-plots",
        "--out",
        str(tmp_path / "p"),
    )
    metrics = json.loads((tmp_path / "p" / "metrics.json").read_text())
    assert metrics["mode"] == "paper"
    assert proc.returncode in (0, 1)  # 1 = not every run formed, which is a result


def test_bad_config_names_file_and_key(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("n: 6\ncomms: {delay: -1}\n")
    proc = _swarm("formation", "--config", str(cfg), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert f"{cfg}: comms.delay: Input should be greater than or equal to 0" in proc.stderr
