"""The paper's Figures 3–7, paper mode beside the distributed law, from one seeded start.

    python -m swarm_tools.formation_sim.side_by_side [--config config/formation_paper.yaml]
        [--seed 0] [--exact] --out DIR

Rows: Fig. 3 start and formed circle; Fig. 4 tracks along the line; Fig. 5 time to reach
each waypoint; Fig. 6 x and y of every robot against time (line); Fig. 7 the same on the
sine path. Columns: paper mode, distributed mode. ``--exact`` uses the appendix's start
(``round(rand(N,2)*100)``, no minimum spacing) and its 100 line points (0:10:990).
Writes ``DIR/paper_side_by_side.png``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path as FsPath

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from swarm_common.config import load_model
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import Trajectory, run
from swarm_tools.formation_sim.evaluate import evaluate, step_series, waypoint_times

MODES = ("paper", "distributed")


def exact(cfg: FormationSimConfig) -> FormationSimConfig:
    """The appendix's start and its 100 points on the diagonal line."""
    data = cfg.model_dump()
    data["start"] = {"size": 100.0, "offset": (0.0, 0.0), "rounded": True}
    line = data["missions"]["line"]
    line["path"] = {"kind": "line", "start": (0.0, 0.0), "end": (990.0, 990.0),
                    "spacing": 10.0 * 2**0.5}  # fmt: skip
    return FormationSimConfig.model_validate(data)


def _runs(cfg: FormationSimConfig, seed: int) -> dict[tuple[str, str], Trajectory]:
    out = {}
    for mode in MODES:
        c = cfg.model_copy(update={"mode": mode})
        for name in ("line", "sine"):
            out[(mode, name)] = run(c, name, c.missions[name], seed)
    return out


def figure(cfg: FormationSimConfig, seed: int, out: FsPath) -> FsPath:
    """Run both modes on the line and the sine path; draw the five rows."""
    runs = _runs(cfg, seed)
    fig, axes = plt.subplots(5, 2, figsize=(12.0, 26.0))
    for col, mode in enumerate(MODES):
        tr = runs[(mode, "line")]
        m = evaluate(tr, cfg.thresholds, 1.0, step_series(tr))
        conv = m.get("appendix_converged_s", math.nan)
        formed = conv if mode == "paper" else m["time_to_form_s"]
        k = len(tr.time) - 1 if not math.isfinite(formed) else min(round(formed / tr.dt),
                                                                     len(tr.time) - 1)  # fmt: skip
        ax = axes[0, col]
        a = np.linspace(0, 2 * np.pi, 361)
        c = tr.ref_centre[k]
        ax.plot(c[0] + tr.radius * np.cos(a), c[1] + tr.radius * np.sin(a), "--", c="0.6")
        ax.scatter(*tr.pos[0].T, s=14, c="tab:red", marker="x", label="start")
        ax.scatter(*tr.pos[k].T, s=20, c="tab:blue", label=f"t = {tr.time[k]:.0f} s")
        what = "appendix test passed" if mode == "paper" else "formed"
        ax.set_title(f"Fig. 3, {mode}: {what} at {formed:.0f} s" if math.isfinite(formed)
                     else f"Fig. 3, {mode}: never {what}")  # fmt: skip
        ax.set_aspect("equal")
        ax.legend(fontsize=8)
        ax = axes[1, col]
        ax.plot(*tr.path.waypoints.T, "k:", lw=1)
        stride = max(1, len(tr.time) // 2000)
        for i in range(tr.pos.shape[1]):
            ax.plot(*tr.pos[::stride, i].T, lw=0.5)
        ax.set_aspect("equal")
        ax.set_title(f"Fig. 4, {mode}: tracks along the line ({tr.time[-1]:.0f} s)")
        ax = axes[2, col]
        for name in ("line", "sine"):
            times = np.asarray(waypoint_times(runs[(mode, name)]))
            ax.plot(np.arange(len(times)), times, label=name)
        ax.set_xlabel("waypoint")
        ax.set_ylabel("time reached (s = iterations)")
        ax.set_title(f"Fig. 5, {mode}: time to each waypoint")
        ax.legend(fontsize=8)
        for row, name in ((3, "line"), (4, "sine")):
            tr_ = runs[(mode, name)]
            ax = axes[row, col]
            stride = max(1, len(tr_.time) // 2000)
            ax.plot(tr_.time[::stride], tr_.pos[::stride, :, 0], lw=0.4, c="tab:blue")
            ax.plot(tr_.time[::stride], tr_.pos[::stride, :, 1], lw=0.4, c="tab:orange")
            ax.set_xlabel("time (s = iterations)")
            ax.set_ylabel("x (blue), y (orange), m")
            ax.set_title(f"Fig. {row + 3}, {mode}: robot positions over time, {name} path")
    out.mkdir(parents=True, exist_ok=True)
    path = out / "paper_side_by_side.png"
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = FsPath(__file__).resolve().parents[2]
    ap.add_argument("--config", type=FsPath, default=root / "config" / "formation_paper.yaml")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--exact", action="store_true", help="the appendix's start and 100 points")
    ap.add_argument("--out", type=FsPath, required=True)
    args = ap.parse_args()
    cfg = load_model(args.config, FormationSimConfig)
    print(figure(exact(cfg) if args.exact else cfg, args.seed, args.out))


if __name__ == "__main__":
    main()
