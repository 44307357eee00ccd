"""PNG figures in the spirit of the paper's Figures 3–7 (matplotlib, no display needed).

Maps are drawn north up and east to the right (a trajectory's first coordinate is north,
its second east, in metres of the swarm frame). ``subject`` names what was drawn in each
title: a simulated run (``distributed mode, seed 3``) or a flight (``flight of swarm demo``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from swarm_tools.formation_sim.config import Thresholds
from swarm_tools.formation_sim.engine import Trajectory

EAST, NORTH = "east (m)", "north (m)"


def _subject(tr: Trajectory, subject: str | None) -> str:
    return subject or f"{tr.mode} mode, seed {tr.seed}"


def _en(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(east, north) of north/east points, to plot east across and north up."""
    return points[..., 1], points[..., 0]


def _map_axes(ax: plt.Axes) -> None:
    ax.set_aspect("equal")
    ax.set_xlabel(EAST)
    ax.set_ylabel(NORTH)
    ax.grid(True, lw=0.3, alpha=0.5)


def _map_size(span: np.ndarray, most: float, legend: float = 0.0) -> tuple[float, float]:
    """Inches for a map of ``span`` (north, east metres): the longer side ``most``, plus
    ``legend`` inches of width for a legend beside it."""
    tall = float(span[0] / max(span[1], 1e-9))
    width, height = (most, most * tall) if tall <= 1 else (most / tall, most)
    return float(np.clip(width, 3.0, most)) + 1.0 + legend, float(np.clip(height, 3.0, most)) + 0.8


def _legend_outside(ax: plt.Axes) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0.0)


def _circle(ax: plt.Axes, centre: np.ndarray, radius: float, **kw: Any) -> None:
    a = np.linspace(0, 2 * np.pi, 361)
    ax.plot(centre[1] + radius * np.sin(a), centre[0] + radius * np.cos(a), **kw)


def draw_obstacles(ax: plt.Axes, tr: Trajectory) -> None:
    """The map's obstacles filled, their margins dashed (nothing without obstacles)."""
    if tr.obstacles is None:
        return
    omap = tr.obstacles.map
    for c, r, m in zip(omap.disc_centre, omap.disc_radius, omap.disc_margin, strict=True):
        ax.add_patch(plt.Circle((c[1], c[0]), r, color="tab:brown", alpha=0.6, lw=0))
        _circle(ax, c, r + m, color="tab:brown", ls="--", lw=0.7)
    for i, poly in enumerate(omap.poly_inside):
        ax.add_patch(plt.Polygon(poly[:, ::-1], closed=True, color="tab:brown", alpha=0.6, lw=0))
        margin = float(omap.seg_margin[omap.seg_owner == i][0])
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):  # margin: edges moved out
            d = b - a
            n = np.array([d[1], -d[0]]) / max(float(np.hypot(*d)), 1e-9)
            for side in (1.0, -1.0):
                ax.plot(*_en(np.array([a + side * n * margin, b + side * n * margin])),
                        color="tab:brown", ls="--", lw=0.5)  # fmt: skip


def formation_figure(
    tr: Trajectory, formed_time_s: float, out: FsPath, subject: str | None = None
) -> FsPath:
    """Fig. 3: initial positions and the formed circle around the first path point."""
    formed = math.isfinite(formed_time_s)
    k = min(len(tr.time) - 1 if not formed else round(formed_time_s / tr.dt), len(tr.time) - 1)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    _circle(ax, tr.ref_centre[k], tr.radius, color="0.6", ls="--", lw=1,
            label=f"ideal circle, R = {tr.radius:g} m")  # fmt: skip
    ax.scatter(*_en(tr.pos[0]), s=18, c="tab:red", marker="x", label="start (t = 0 s)")
    alive = tr.alive[k]
    when = "formed" if formed else "not formed; last"
    ax.scatter(*_en(tr.pos[k][alive]), s=28, c="tab:blue", label=f"{when} (t = {tr.time[k]:.0f} s)")
    ax.plot(*_en(tr.ref_centre[k]), "k+", ms=10, label="ring centre (on the path)")
    _map_axes(ax)
    ax.set_title(f"{_subject(tr, subject)}: N = {tr.pos.shape[1]}, forming the circle")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, out / "formation.png")


def trajectories_figure(
    tr: Trajectory,
    out: FsPath,
    subject: str | None = None,
    notes: Sequence[tuple[tuple[float, float], str]] = (),
) -> FsPath:
    """Figs. 4, 6 and 7: every vehicle's track along the path, with the start and end rings;
    ``notes``: text at (north, east) points (a flight's sensed obstacles: who, when)."""
    flat = tr.pos.reshape(-1, 2)
    span = np.nan_to_num(np.nanmax(flat, axis=0) - np.nanmin(flat, axis=0), nan=1.0) + 1e-9
    fig, ax = plt.subplots(figsize=_map_size(span, 9.0, legend=3.0))
    ax.plot(*_en(tr.path.waypoints), color="k", lw=1, ls=":", marker=".", label="path, waypoints")
    stride = max(1, len(tr.time) // 2000)
    for i in range(tr.pos.shape[1]):
        ax.plot(*_en(tr.pos[::stride, i]), lw=0.5, alpha=0.7)
    ax.scatter(*_en(tr.pos[0]), s=8, c="k", marker="x", label="start")
    ax.scatter(*_en(tr.pos[-1][tr.alive[-1]]), s=12, c="tab:blue",
               label=f"end (t = {tr.time[-1]:.0f} s)")  # fmt: skip
    _circle(ax, tr.ref_centre[-1], tr.radius, color="0.5", ls="--", lw=0.8,
            label=f"ideal circle at the end, R = {tr.radius:g} m")  # fmt: skip
    if tr.obstacles is not None:
        draw_obstacles(ax, tr)
        _snapshots(ax, tr)
    for (north, east), text in notes:
        ax.annotate(text, (east, north), xytext=(6, -12), textcoords="offset points",
                    fontsize=7, color="tab:brown")  # fmt: skip
    _map_axes(ax)
    ax.set_title(f"{_subject(tr, subject)} on the {tr.mission} path: tracks, one per vehicle")
    _legend_outside(ax)
    return _save(fig, out / f"trajectories_{tr.mission}.png")


def _snapshots(ax: plt.Axes, tr: Trajectory, count: int = 6) -> None:
    """The swarm at a few instants in transit, as the paper's figures show it."""
    moving = np.flatnonzero((tr.phase == 1).any(axis=1))
    if moving.size == 0:
        return
    for k in np.linspace(moving[0], moving[-1], count).round().astype(int):
        alive = tr.alive[k]
        ax.scatter(*_en(tr.pos[k][alive]), s=6, c="tab:purple", zorder=3)


def waypoint_figure(
    times: dict[str, list[float]], mode: str, out: FsPath, subject: str | None = None
) -> FsPath:
    """Fig. 5: seconds from each waypoint to the next, per mission (waypoint 0 is the
    path's start: reaching waypoint 1 includes forming the circle there)."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for name, t in times.items():
        arr = np.asarray(t, dtype=float)
        per = np.diff(arr)  # per[k-1]: from waypoint k-1 to waypoint k
        idx = np.arange(1, len(arr))
        ok = np.isfinite(per)
        label = f"{name} path: {int(ok.sum())} of {len(per)} legs flown"
        line = ax.plot(idx[ok], per[ok], marker="o", ms=3, lw=0.8, label=label)[0]
        if ok.any() and ok[0]:
            ax.annotate("includes forming", (1, per[0]), textcoords="offset points",
                        xytext=(8, 0), fontsize=8, color=line.get_color(), va="center")  # fmt: skip
    ax.set_xlabel("waypoint reached (index; 0 is the path's start)")
    ax.set_ylabel("time from the previous waypoint (s)")
    ax.set_ylim(bottom=0)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_title(f"{subject or f'{mode} mode'}: time per leg of the path (swarm's median)")
    ax.legend(fontsize=8)
    return _save(fig, out / "waypoint_times.png")


def shape_figure(
    tr: Trajectory,
    gap_cv: np.ndarray,
    radius_rel: np.ndarray,
    out: FsPath,
    thresholds: Thresholds | None = None,
    subject: str | None = None,
) -> FsPath:
    """Spacing (gap CV) and radius error (RMS ÷ R) over time, with the configured limits."""
    th = thresholds or Thresholds()
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    (gap,) = ax.semilogy(tr.time, np.maximum(gap_cv, 1e-6), label="gap CV")
    (rad,) = ax.semilogy(tr.time, np.maximum(radius_rel, 1e-6), label="radius RMS ÷ R")
    ax.axhline(th.formed_gap_cv, color=gap.get_color(), ls=":", lw=1,
               label=f"formed: gap CV ≤ {th.formed_gap_cv:g}")  # fmt: skip
    ax.axhline(th.transit_gap_cv, color=gap.get_color(), ls="-.", lw=0.8,
               label=f"transit: gap CV ≤ {th.transit_gap_cv:g}")  # fmt: skip
    ax.axhline(th.formed_radius_rms, color=rad.get_color(), ls=":", lw=1,
               label=f"formed: radius RMS ≤ {th.formed_radius_rms:g} R")  # fmt: skip
    ax.set_xlabel("time (s)")
    ax.set_ylabel("gap CV, radius RMS ÷ R (ratios)")
    ax.grid(True, which="both", lw=0.3, alpha=0.4)
    ax.set_title(f"{_subject(tr, subject)} on the {tr.mission} path: shape over time")
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, out / f"shape_{tr.mission}.png")


def ratio_histogram(ratios: list[float], mode: str, out: FsPath) -> FsPath:
    """Distribution of time to form ÷ T* over seeds."""
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    finite = [r for r in ratios if math.isfinite(r)]
    ax.hist(finite, bins=30, color="tab:blue", label="runs")
    ax.axvline(3.0, color="tab:red", ls="--", label="3 × T*")
    ax.set_xlabel("time to form ÷ T* (ratio)")
    ax.set_ylabel("runs")
    ax.set_title(f"{mode} mode: {len(finite)}/{len(ratios)} runs formed")
    ax.legend(fontsize=8)
    return _save(fig, out / "form_ratio_hist.png")


def _save(fig: plt.Figure, path: FsPath) -> FsPath:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # a legend beside a narrow map stays whole
    plt.close(fig)
    return path


def animation(
    tr: Trajectory, out: FsPath, seconds: float = 12.0, fps: int = 10, subject: str | None = None
) -> FsPath:
    """The flight as a GIF: vehicles with their ids, recent tracks, the path, the ideal circle."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    frames = np.unique(np.linspace(0, len(tr.time) - 1, int(seconds * fps)).round().astype(int))
    finite = tr.pos[np.isfinite(tr.pos).all(axis=-1)]
    lo = np.minimum(finite.min(axis=0), tr.path.waypoints.min(axis=0)) - tr.radius * 0.3
    hi = np.maximum(finite.max(axis=0), tr.path.waypoints.max(axis=0)) + tr.radius * 0.3
    span = hi - lo
    fig, ax = plt.subplots(figsize=_map_size(span, 9.0, legend=2.5))
    ax.plot(*_en(tr.path.waypoints), color="k", lw=0.8, ls=":", marker=".", label="path")
    ax.set_xlim(lo[1], hi[1])
    ax.set_ylim(lo[0], hi[0])
    _map_axes(ax)
    draw_obstacles(ax, tr)
    a = np.linspace(0, 2 * np.pi, 181)
    (ring,) = ax.plot(
        [], [], color="0.6", ls="--", lw=0.8, label=f"ideal circle, R = {tr.radius:g} m"
    )
    n = tr.pos.shape[1]
    tails = [ax.plot([], [], lw=0.6, alpha=0.6)[0] for _ in range(n)]
    dots = ax.scatter(*_en(tr.pos[0]), s=24, c="tab:blue", zorder=3, label="vehicle (id)")
    labels = [
        ax.annotate(str(i), (0.0, 0.0), xytext=(4, 4), textcoords="offset points", fontsize=8,
                    zorder=4)
        for i in range(n)
    ]  # fmt: skip
    _legend_outside(ax)
    title = ax.set_title("")
    tail_steps = max(1, round(5.0 / tr.dt))

    def draw(k: int) -> list[Any]:
        c = tr.ref_centre[k]
        ring.set_data(c[1] + tr.radius * np.sin(a), c[0] + tr.radius * np.cos(a))
        for i, line in enumerate(tails):
            line.set_data(*_en(tr.pos[max(0, k - tail_steps) : k + 1, i]))
        shown = np.where(tr.alive[k][:, None], tr.pos[k], np.nan)
        dots.set_offsets(np.c_[_en(shown)])
        for i, text in enumerate(labels):
            visible = bool(tr.alive[k][i] and np.isfinite(tr.pos[k][i]).all())
            text.set_visible(visible)
            if visible:
                text.xy = (tr.pos[k][i][1], tr.pos[k][i][0])
        title.set_text(f"{_subject(tr, subject)} on the {tr.mission} path, t = {tr.time[k]:.0f} s")
        return [ring, dots, title, *tails, *labels]

    draw(int(frames[-1]))  # the longest title, for the layout
    fig.tight_layout()
    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    path = out / f"flight_{tr.mission}.gif"
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=90)
    plt.close(fig)
    return path
