"""PNG figures in the spirit of the paper's Figures 3–7 (matplotlib, no display needed)."""

from __future__ import annotations

import math
from pathlib import Path as FsPath
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from swarm_tools.formation_sim.engine import Trajectory


def _circle(ax: plt.Axes, centre: np.ndarray, radius: float, **kw: Any) -> None:
    a = np.linspace(0, 2 * np.pi, 361)
    ax.plot(centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), **kw)


def draw_obstacles(ax: plt.Axes, tr: Trajectory) -> None:
    """The map's obstacles filled, their margins dashed (nothing without obstacles)."""
    if tr.obstacles is None:
        return
    omap = tr.obstacles.map
    for c, r, m in zip(omap.disc_centre, omap.disc_radius, omap.disc_margin, strict=True):
        ax.add_patch(plt.Circle(tuple(c), r, color="tab:brown", alpha=0.6, lw=0))
        _circle(ax, c, r + m, color="tab:brown", ls="--", lw=0.7)
    for i, poly in enumerate(omap.poly_inside):
        ax.add_patch(plt.Polygon(poly, closed=True, color="tab:brown", alpha=0.6, lw=0))
        margin = float(omap.seg_margin[omap.seg_owner == i][0])
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):  # margin: edges moved out
            d = b - a
            n = np.array([d[1], -d[0]]) / max(float(np.hypot(*d)), 1e-9)
            for side in (1.0, -1.0):
                ax.plot(*np.array([a + side * n * margin, b + side * n * margin]).T,
                        color="tab:brown", ls="--", lw=0.5)  # fmt: skip


def formation_figure(tr: Trajectory, formed_time_s: float, out: FsPath) -> FsPath:
    """Fig. 3: initial positions and the formed circle around the first path point."""
    k = len(tr.time) - 1 if not math.isfinite(formed_time_s) else round(formed_time_s / tr.dt)
    k = min(k, len(tr.time) - 1)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    _circle(ax, tr.ref_centre[k], tr.radius, color="0.6", ls="--", lw=1, label="ideal circle")
    ax.scatter(tr.pos[0][:, 0], tr.pos[0][:, 1], s=18, c="tab:red", marker="x", label="start")
    alive = tr.alive[k]
    ax.scatter(
        tr.pos[k][alive][:, 0],
        tr.pos[k][alive][:, 1],
        s=28,
        c="tab:blue",
        label=f"formed (t = {tr.time[k]:.0f} s)",
    )
    ax.plot(*tr.ref_centre[k], "k+", ms=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{tr.mode} mode, N = {tr.pos.shape[1]}, R = {tr.radius:g} m, seed {tr.seed}")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, out / "formation.png")


def trajectories_figure(tr: Trajectory, out: FsPath) -> FsPath:
    """Figs. 4, 6 and 7: every vehicle's track along the path, with the start and end rings."""
    flat = tr.pos.reshape(-1, 2)
    span = np.nan_to_num(np.nanmax(flat, axis=0) - np.nanmin(flat, axis=0), nan=1.0) + 1e-9
    fig, ax = plt.subplots(figsize=(9.0, float(np.clip(9.0 * span[1] / span[0], 3.0, 9.0)) + 0.8))
    ax.plot(*tr.path.waypoints.T, color="k", lw=1, ls=":", label="path")
    stride = max(1, len(tr.time) // 2000)
    for i in range(tr.pos.shape[1]):
        ax.plot(*tr.pos[::stride, i].T, lw=0.5, alpha=0.7)
    ax.scatter(tr.pos[0][:, 0], tr.pos[0][:, 1], s=8, c="k", marker="x", label="start")
    ax.scatter(
        tr.pos[-1][tr.alive[-1]][:, 0],
        tr.pos[-1][tr.alive[-1]][:, 1],
        s=12,
        c="tab:blue",
        label="end",
    )
    _circle(ax, tr.ref_centre[-1], tr.radius, color="0.5", ls="--", lw=0.8)
    if tr.obstacles is not None:
        draw_obstacles(ax, tr)
        _snapshots(ax, tr)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{tr.mode} mode on the {tr.mission} path: trajectories ({tr.time[-1]:.0f} s)")
    ax.legend(loc="lower right", fontsize=8)
    return _save(fig, out / f"trajectories_{tr.mission}.png")


def _snapshots(ax: plt.Axes, tr: Trajectory, count: int = 6) -> None:
    """The swarm at a few instants in transit, as the paper's figures show it."""
    moving = np.flatnonzero((tr.phase == 1).any(axis=1))
    if moving.size == 0:
        return
    for k in np.linspace(moving[0], moving[-1], count).round().astype(int):
        alive = tr.alive[k]
        ax.scatter(tr.pos[k][alive][:, 0], tr.pos[k][alive][:, 1], s=6, c="tab:purple", zorder=3)


def waypoint_figure(times: dict[str, list[float]], mode: str, out: FsPath) -> FsPath:
    """Fig. 5: time spent reaching each waypoint, per mission."""
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    for name, t in times.items():
        arr = np.asarray(t, dtype=float)
        per = np.diff(np.concatenate([[0.0], arr]))
        ax.plot(np.arange(len(per)), per, marker=".", lw=0.8, label=name)
    ax.set_yscale("symlog", linthresh=10)
    ax.set_xlabel("waypoint index")
    ax.set_ylabel("time to reach it (s)")
    ax.set_title(f"{mode} mode: time per waypoint (index 0 includes forming the circle)")
    ax.legend(fontsize=8)
    return _save(fig, out / "waypoint_times.png")


def shape_figure(tr: Trajectory, gap_cv: np.ndarray, radius_rel: np.ndarray, out: FsPath) -> FsPath:
    """Spacing (gap CV) and radius error (RMS ÷ R) over time."""
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    ax.semilogy(tr.time, np.maximum(gap_cv, 1e-6), label="gap CV")
    ax.semilogy(tr.time, np.maximum(radius_rel, 1e-6), label="radius RMS ÷ R")
    ax.axhline(0.02, color="tab:blue", ls=":", lw=0.8)
    ax.axhline(0.01, color="tab:orange", ls=":", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_title(f"{tr.mode} mode on the {tr.mission} path: shape over time")
    ax.legend(fontsize=8)
    return _save(fig, out / f"shape_{tr.mission}.png")


def ratio_histogram(ratios: list[float], mode: str, out: FsPath) -> FsPath:
    """Distribution of time to form ÷ T* over seeds."""
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    finite = [r for r in ratios if math.isfinite(r)]
    ax.hist(finite, bins=30, color="tab:blue")
    ax.axvline(3.0, color="tab:red", ls="--", label="3 × T*")
    ax.set_xlabel("time to form ÷ T*")
    ax.set_ylabel("runs")
    ax.set_title(f"{mode} mode: {len(finite)}/{len(ratios)} runs formed")
    ax.legend(fontsize=8)
    return _save(fig, out / "form_ratio_hist.png")


def _save(fig: plt.Figure, path: FsPath) -> FsPath:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def animation(tr: Trajectory, out: FsPath, seconds: float = 12.0, fps: int = 10) -> FsPath:
    """The flight as a GIF: vehicles, their recent tracks, the path and the ideal circle."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    frames = np.unique(np.linspace(0, len(tr.time) - 1, int(seconds * fps)).round().astype(int))
    finite = tr.pos[np.isfinite(tr.pos).all(axis=-1)]
    lo = np.minimum(finite.min(axis=0), tr.path.waypoints.min(axis=0)) - tr.radius * 0.3
    hi = np.maximum(finite.max(axis=0), tr.path.waypoints.max(axis=0)) + tr.radius * 0.3
    span = hi - lo
    fig, ax = plt.subplots(figsize=(8.0, float(np.clip(8.0 * span[1] / span[0], 3.0, 8.0)) + 0.6))
    ax.plot(*tr.path.waypoints.T, color="k", lw=0.8, ls=":")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    draw_obstacles(ax, tr)
    a = np.linspace(0, 2 * np.pi, 181)
    (ring,) = ax.plot([], [], color="0.6", ls="--", lw=0.8)
    tails = [ax.plot([], [], lw=0.6, alpha=0.6)[0] for _ in range(tr.pos.shape[1])]
    dots = ax.scatter(tr.pos[0][:, 0], tr.pos[0][:, 1], s=16, c="tab:blue", zorder=3)
    title = ax.set_title("")
    tail_steps = max(1, round(5.0 / tr.dt))

    def draw(k: int) -> list[Any]:
        c = tr.ref_centre[k]
        ring.set_data(c[0] + tr.radius * np.cos(a), c[1] + tr.radius * np.sin(a))
        for i, line in enumerate(tails):
            seg = tr.pos[max(0, k - tail_steps) : k + 1, i]
            line.set_data(seg[:, 0], seg[:, 1])
        dots.set_offsets(np.where(tr.alive[k][:, None], tr.pos[k], np.nan))
        title.set_text(f"{tr.mode} mode on the {tr.mission} path, t = {tr.time[k]:.0f} s")
        return [ring, dots, title, *tails]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    path = out / f"flight_{tr.mission}.gif"
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=72)
    plt.close(fig)
    return path
