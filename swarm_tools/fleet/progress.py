"""The swarm at a glance, from what an operator station hears: for progress and the monitor."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.mission.path import Path
from swarm_tools.analysis.metrics import snapshot
from swarm_tools.fleet.watcher import Heard

FRESH_S = 1.0


@dataclass(frozen=True)
class SwarmSummary:
    alive: int
    fresh: int  # vehicles whose state arrived within FRESH_S
    states: Counter[str]  # daemon states from the statuses
    waypoint: int  # median waypoint index reached
    waypoints: int
    progress_m: float  # median arc length
    gap_cv: float
    radius_rms_m: float
    min_separation_m: float

    def line(self, elapsed: float, remaining: float | None) -> str:
        states = " ".join(f"{_word(k)} {v}" for k, v in sorted(self.states.items())) or "-"
        left = f", ~{remaining:.0f} s left" if remaining is not None else ""
        return (
            f"[{elapsed:6.1f} s] {states} | alive {self.alive} | waypoint "
            f"{self.waypoint}/{self.waypoints - 1} | gap CV {_f(self.gap_cv, 3)} | "
            f"radius err {_f(self.radius_rms_m, 2)} m | min sep {_f(self.min_separation_m, 1)} m"
            f"{left}"
        )


def _word(x: str) -> str:
    """A state name as a vehicle sent it, made one printable word (no escape, no newline)."""
    return "_".join("".join(c if c.isprintable() else "?" for c in x[:20]).split()) or "-"


def _f(x: float, digits: int) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else "-"


def summarise(
    latest: dict[int, Heard],
    statuses: dict[int, dict[str, Any]],
    alive: set[int],
    path: Path | None,
    radius: float,
    now: float,
) -> SwarmSummary:
    """Shape of the ring about the path point at the swarm's median progress (about the
    centroid when no path is known)."""
    fresh = [h.msg for v, h in latest.items() if v in alive and now - h.received <= FRESH_S]
    s = float(np.median([m.s for m in fresh])) if fresh else 0.0
    gap_cv = radius_err = min_sep = math.nan
    if len(fresh) >= 2:
        pos = np.array([m.pos[:2] for m in fresh])
        centre = path.point(np.array(s)) if path is not None else pos.mean(axis=0)
        snap = snapshot(pos, centre, radius)
        gap_cv, radius_err, min_sep = snap.gap_cv, snap.radius_rms_m, snap.min_separation_m
    return SwarmSummary(
        alive=len(alive), fresh=len(fresh),
        states=Counter(str(st.get("state", "?")) for v, st in statuses.items() if v in alive),
        waypoint=int(path.waypoint_index(np.array(s))) if path is not None else 0,
        waypoints=len(path.waypoints) if path is not None else 1,
        progress_m=s, gap_cv=gap_cv, radius_rms_m=radius_err, min_separation_m=min_sep,
    )  # fmt: skip
