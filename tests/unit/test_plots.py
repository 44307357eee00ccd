"""Plots a reader can trust: limits from the config, axes with units and north/east,
legends, titles true to what was drawn."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest

from companion.mission.spec import MissionSpec
from swarm_tools.formation_sim import plots
from swarm_tools.formation_sim.config import FormationSimConfig, Thresholds
from swarm_tools.formation_sim.engine import Trajectory, run


@pytest.fixture(scope="module")
def trajectory() -> Trajectory:
    cfg = FormationSimConfig.model_validate(
        {"n": 5, "dt": 0.5, "max_time": 40, "start": {"size": 20},
         "distributed": {"radius": 10, "comm_range": 100, "v_max": 4, "safety_distance": 2}}
    )  # fmt: skip
    return run(cfg, "line", MissionSpec.model_validate({"path": {"kind": "line"}}), 3)


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every figure a plot function saves, kept open for the test to read."""
    kept: list[Any] = []

    def keep(fig: Any, path: Path) -> Path:
        kept.append(fig)
        return path

    monkeypatch.setattr(plots, "_save", keep)
    yield kept
    for fig in kept:
        plt.close(fig)


def test_shape_limits_come_from_the_thresholds(trajectory: Trajectory, figures: list[Any]) -> None:
    n = len(trajectory.time)
    th = Thresholds(formed_gap_cv=0.04, formed_radius_rms=0.025, transit_gap_cv=0.07)
    plots.shape_figure(trajectory, np.full(n, 0.1), np.full(n, 0.1), Path("x"), th, "flight")
    ax = figures[0].axes[0]
    flat = {round(float(line.get_ydata()[0]), 6) for line in ax.lines[2:]}
    assert flat == {0.04, 0.025, 0.07}
    assert ax.get_ylabel() and ax.get_xlabel() == "time (s)"
    labels = ax.get_legend_handles_labels()[1]
    assert "formed: radius RMS ≤ 0.025 R" in labels and "formed: gap CV ≤ 0.04" in labels
    assert ax.get_title().startswith("flight on the line path")


def test_maps_are_north_up_east_right_with_units(
    trajectory: Trajectory, figures: list[Any]
) -> None:
    plots.formation_figure(trajectory, 20.0, Path("x"), "flight of swarm demo")
    plots.trajectories_figure(trajectory, Path("x"))
    for fig in figures:
        ax = fig.axes[0]
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("east (m)", "north (m)")
        assert ax.get_legend() is not None
    assert "seed" not in figures[0].axes[0].get_title()  # a flight has none
    assert "seed 3" in figures[1].axes[0].get_title()  # a simulated run says which
    start = figures[1].axes[0].collections[0].get_offsets()
    assert np.allclose(start, trajectory.pos[0][:, ::-1])  # (east, north) plotted


def test_waypoint_times_are_per_leg_on_a_linear_axis(figures: list[Any]) -> None:
    plots.waypoint_figure({"line": [0.0, 30.0, 40.0, float("nan")]}, "distributed", Path("x"))
    ax = figures[0].axes[0]
    assert ax.get_yscale() == "linear" and "(s)" in ax.get_ylabel()
    x, y = ax.lines[0].get_data()
    assert list(x) == [1, 2] and list(y) == [30.0, 10.0]  # the leg not flown is left out
    assert ax.get_legend_handles_labels()[1] == ["line path: 2 of 3 legs flown"]
    assert any("forming" in t.get_text() for t in ax.texts)
