"""What the web monitor's page shows, as one JSON-able dict (pure: no I/O, no clock)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.bus.codec import ARMED, FORMED, OFFBOARD
from companion.mission.path import Path
from swarm_tools.fleet.progress import summarise
from swarm_tools.fleet.sensed import SensedObstacle

if TYPE_CHECKING:  # the monitor imports this module
    from swarm_tools.monitor import SwarmView

FRESH_S = 1.0  # a vehicle's state older than this is shown as stale


@dataclass(frozen=True)
class Scene:
    """What does not change during a flight: the path, the ring's radius, the geofence, the
    map's obstacles (``{"id": index in mission.obstacles, **geometry}``)."""

    swarm: str
    radius: float
    path: Path | None = None
    fence: dict[str, Any] = field(default_factory=dict)  # centre+radius or polygon, m
    obstacles: list[dict[str, Any]] = field(default_factory=list)


def _finite(x: float, digits: int = 2) -> float | None:
    return round(x, digits) if math.isfinite(x) else None


def _vehicle(vid: int, view: SwarmView, alive: bool, rate: float, now: float) -> dict[str, Any]:
    heard, st = view.latest.get(vid), view.statuses.get(vid)
    v: dict[str, Any] = {"id": vid, "up": alive, "rate_hz": round(rate, 1)}
    if heard is not None:
        m = heard.msg
        age = max(0.0, now - heard.received)
        v.update(
            north=_finite(m.pos[0]), east=_finite(m.pos[1]), alt=_finite(-m.pos[2]),
            speed=_finite(math.hypot(*m.vel[:2])), armed=bool(m.flags & ARMED),
            offboard=bool(m.flags & OFFBOARD), formed=bool(m.flags & FORMED),
            age_s=round(age, 2), fresh=age <= FRESH_S, s=_finite(m.s, 1),
        )  # fmt: skip
    if st is not None:
        v.update(
            state=st.state, reason=st.reason[:200], neighbours=st.neighbours,
            obstacles=list(st.obstacles), held=(st.progress_held or "")[:200],
            rejects=sum(st.rejects.values()), overruns=st.overruns,
            zenoh_reopens=st.zenoh_reopens,
            lost_pct=None if (lost := st.missed_share) is None else round(100 * lost, 1),
        )  # fmt: skip
        v.update(
            mode=st.mode or None, autopilot_link=st.autopilot_link,
            autopilot_age_s=st.autopilot_age, battery_v=st.battery_v,
            battery_pct=st.battery_pct, gps_fix=st.gps_fix, gps_sats=st.gps_sats,
        )  # fmt: skip
    return v


def snapshot(
    view: SwarmView,
    scene: Scene,
    rates: dict[int, float],
    now: float,
    sensed: Sequence[SensedObstacle] = (),
    wall: float = math.nan,
) -> dict[str, Any]:
    """The page's whole state: vehicles, the ring and its target, path, fence, the map's
    obstacles, the ``sensed`` ones (who shared each first, when, who knows it; ages from
    the UNIX time ``wall``), summary. ``obstacles``: the vehicles some vehicle keeps clear of."""
    alive, statuses = view.alive, view.statuses
    ids = sorted(set(view.latest) | set(statuses) | alive)
    summary = summarise(
        view.latest, {v: st.to_dict() for v, st in statuses.items()}, alive, scene.path,
        scene.radius, now,
    )  # fmt: skip
    target: list[float] | None = None
    if scene.path is not None:
        target = [round(float(x), 2) for x in scene.path.point(np.array(summary.progress_m))]
    else:
        pos = [view.latest[v].msg.pos[:2] for v in ids if v in view.latest]
        if pos:
            target = [round(float(x), 2) for x in np.mean(pos, axis=0)]
    obstacles = sorted({o for st in statuses.values() for o in st.obstacles})
    return {
        "swarm": scene.swarm,
        "radius": scene.radius,
        "target": target,
        "path": [] if scene.path is None else np.round(scene.path.waypoints, 2).tolist(),
        "fence": scene.fence,
        "obstacles": obstacles,
        "map_obstacles": scene.obstacles,
        "sensed_obstacles": [o.to_json(wall) for o in sensed],
        "summary": {
            "alive": summary.alive,
            "fresh": summary.fresh,
            "progress_m": _finite(summary.progress_m),
            "gap_cv": _finite(summary.gap_cv, 4),
            "radius_rms_m": _finite(summary.radius_rms_m),
            "min_separation_m": _finite(summary.min_separation_m),
            "states": dict(summary.states),
        },
        "vehicles": [_vehicle(v, view, v in alive, rates.get(v, 0.0), now) for v in ids],
    }
