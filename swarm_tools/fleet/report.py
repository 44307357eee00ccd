"""``swarm report RECORDING --out DIR``: metrics JSON, a Markdown summary, plots, a GIF.

The recording is resampled onto a regular grid from the moment the first vehicle starts
forming, and turned into the offline simulator's :class:`Trajectory`, so the fleet's
flights are measured and drawn by exactly the same code as the simulator's runs: the
mission's obstacles (the map's and the sensed ones) drawn and measured, and when each
vehicle came to know each sensed obstacle (``sensed.csv``) in its ``sensed_seen``. Each
vehicle's Zenoh session re-opens are listed with when the recorder heard of them.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from companion.mission.avoidance import obstacle_plan
from swarm_tools.analysis.assignment import bottleneck_time
from swarm_tools.analysis.jsonio import jsonable
from swarm_tools.fleet.recording import FAULT_STATES, REOPEN_EVENT, Recording, load
from swarm_tools.fleet.sensed import describe
from swarm_tools.formation_sim import plots
from swarm_tools.formation_sim.engine import Trajectory
from swarm_tools.formation_sim.evaluate import evaluate, step_series

STALE_S = 1.0  # a vehicle not heard for this long counts as gone at that instant


def trajectory(rec: Recording, dt: float = 0.1) -> tuple[Trajectory, float]:
    """The recording on a ``dt`` grid from the first 'form' state; and that start time."""
    st = rec.states
    ids = np.unique(st["vehicle"])
    ev = rec.events
    forming = ev["t"][ev["state"] == "form"] if ev.size else np.array([])
    t0 = float(forming.min()) if forming.size else float(st["t"].min())
    end = float(rec.meta.get("ended_t") or st["t"].max())  # not the daemons' shutdown
    grid = np.arange(t0, max(end, t0) + 1e-9, dt)
    T, N = len(grid), len(ids)
    pos, vel = np.full((T, N, 2), np.nan), np.zeros((T, N, 2))
    alive = np.zeros((T, N), dtype=bool)
    phase, s = np.zeros((T, N), dtype=np.int64), np.zeros((T, N))
    for j, vid in enumerate(ids):
        rows = np.sort(st[st["vehicle"] == vid], order="t")
        k = np.searchsorted(rows["t"], grid, side="right") - 1
        heard = k >= 0
        kk = np.maximum(k, 0)
        alive[:, j] = heard & (grid - rows["t"][kk] <= STALE_S)
        pos[:, j] = np.where(heard[:, None], np.c_[rows["north"][kk], rows["east"][kk]], np.nan)
        vel[:, j] = np.c_[rows["v_north"][kk], rows["v_east"][kk]] * heard[:, None]
        phase[:, j], s[:, j] = rows["phase"][kk], rows["s"][kk]
    mission = rec.mission
    path = mission.path.build()
    plan = obstacle_plan(path, list(mission.obstacles), mission.avoidance, rec.meta["radius_m"])
    progress = np.array([np.median(s[k][alive[k]]) if alive[k].any() else 0.0 for k in range(T)])
    m = rec.meta
    tr = Trajectory(
        mode="distributed", mission=rec.mission.path.kind, seed=0, dt=dt,
        radius=m["radius_m"], v_max=m["v_max_mps"], safety_distance=m["safety_distance_m"],
        comm_range=m["comm_range_m"], path=path, time=grid - t0, pos=pos, vel=vel, alive=alive,
        phase=phase, s=s, ref_centre=path.point(progress), guard_steps=0, obstacles=plan,
        sensed_seen=sensed_seen(rec, ids, t0),
    )  # fmt: skip
    return tr, t0


def _sensed_rows(rec: Recording) -> np.ndarray | None:
    rows = rec.sensed
    if rows is None or rows.size == 0 or rows.dtype.names is None:
        return None
    return rows


def sensed_ids(rec: Recording) -> list[int]:
    """The sensed obstacles of the flight: the mission's marked ``sensed`` and any heard."""
    ids = {i for i, o in enumerate(rec.mission.obstacles) if o.sensed}
    rows = _sensed_rows(rec)
    if rows is not None:
        ids |= {int(x) for x in rows["obstacle"]}
    return sorted(ids)


def sensed_seen(rec: Recording, ids: np.ndarray, t0: float) -> np.ndarray | None:
    """(N, O): s from ``t0`` when each vehicle was first heard sharing each sensed obstacle
    (in :func:`sensed_ids` order; inf: never); None for a flight without sensed obstacles."""
    obstacles = sensed_ids(rec)
    if not obstacles:
        return None
    out = np.full((len(ids), len(obstacles)), np.inf)
    rows = _sensed_rows(rec)
    col = {o: j for j, o in enumerate(obstacles)}
    row = {int(v): i for i, v in enumerate(ids)}
    for r in [] if rows is None else rows:
        i, j = row.get(int(r["vehicle"])), col[int(r["obstacle"])]
        if i is not None:
            out[i, j] = min(out[i, j], float(r["t"]) - t0)
    return out


def states_missed_share(final: dict[str, dict[str, Any]]) -> float:
    """Of the neighbours' states the companions should have heard (taken in + lost on the
    way, by the gaps in each sender's sequence), the share lost, from their last statuses;
    NaN when any status lacks the counts (an older daemon) or none was heard."""
    keys = ("states_heard", "states_missed")
    if not final or any(k not in st for st in final.values() for k in keys):
        return math.nan
    heard = sum(int(st["states_heard"]) for st in final.values())
    missed = sum(int(st["states_missed"]) for st in final.values())
    return missed / (heard + missed) if heard + missed else math.nan


def states_per_tick(final: dict[str, dict[str, Any]]) -> float:
    """State messages the companions published per periodic tick (early ones included, so
    it may pass 1; 1/``publish_every`` for a hovering fleet), from their last statuses; NaN
    when any status lacks the count (a daemon from before it was reported) or none ticked."""
    if not final or any("states_sent" not in st for st in final.values()):
        return math.nan
    ticks = sum(int(st.get("ticks", 0)) for st in final.values())
    return sum(int(st["states_sent"]) for st in final.values()) / ticks if ticks else math.nan


def build(folder: FsPath, out: FsPath, animate: bool = True) -> dict[str, Any]:
    """Write ``metrics.json``, ``report.md``, PNG plots and (optionally) a GIF into ``out``."""
    rec = load(folder)
    tr, t0 = trajectory(rec)
    start = tr.alive[0]
    tstar = bottleneck_time(tr.pos[0][start], tr.path.waypoints[0], tr.radius, tr.v_max)
    series = step_series(tr)
    metrics = evaluate(tr, rec.thresholds, tstar, series)
    final = rec.meta.get("final_status", {})
    metrics.update(
        vehicles=int(tr.pos.shape[1]),
        forming_started_s=t0,
        recorded_s=float(rec.states["t"].max()),
        ended_t=rec.meta.get("ended_t"),
        outcome=rec.meta.get("outcome"),
        vehicles_arrived=sum(1 for st in final.values() if st.get("phase", 0) >= 2),
        loop_overruns=sum(int(st.get("overruns", 0)) for st in final.values()),
        loop_ticks=sum(int(st.get("ticks", 0)) for st in final.values()),
        rejected_messages=sum(sum(st.get("rejects", {}).values()) for st in final.values()),
        states_per_tick=states_per_tick(final),
        states_missed_share=states_missed_share(final),
        faults=faults(rec),
        zenoh_reopens=zenoh_reopens(rec),
        sensed_obstacles=sensed_table(rec, tr, t0),
    )
    metrics.pop("states_per_vehicle_s", None)  # the offline simulator's count: not a flight's
    kinds = [(f["kind"], f["vehicle"]) for f in metrics["faults"]]
    metrics.update(
        companion_deaths=sum(1 for k, _ in kinds if k == "died"),
        companion_restarts=sum(1 for k, _ in kinds if k == "restarted"),
        vehicles_given_up=sorted({v for k, v in kinds if k == "gave_up"}),
    )
    out.mkdir(parents=True, exist_ok=True)
    who = f"flight of swarm {rec.meta.get('swarm', '?')}"  # a flight has no seed
    figures = [
        plots.formation_figure(tr, metrics["time_to_form_s"], out, who),
        plots.trajectories_figure(tr, out, who, sensed_notes(metrics["sensed_obstacles"])),
        plots.waypoint_figure({tr.mission: metrics["waypoint_times_s"]}, tr.mode, out, who),
        plots.shape_figure(tr, series.gap_cv, series.radius_rel, out, rec.thresholds, who),
    ]
    if animate:
        figures.append(plots.animation(tr, out, subject=who))
    (out / "metrics.json").write_text(json.dumps(jsonable(metrics), indent=2))
    (out / "report.md").write_text(summary(metrics, rec, [f.name for f in figures]))
    return metrics


def faults(rec: Recording) -> list[dict[str, Any]]:
    """The launcher's events about companion processes (died, restarted, gave up), in order."""
    ev = rec.events
    if ev.size == 0 or ev.dtype.names is None or "state" not in ev.dtype.names:
        return []
    rows = ev[np.isin(ev["state"].astype(str), FAULT_STATES)]
    return [
        {"t": float(r["t"]), "vehicle": int(r["vehicle"]), "kind": str(r["state"]),
         "detail": str(r["reason"]) if "reason" in ev.dtype.names else ""}
        for r in rows
    ]  # fmt: skip


def zenoh_reopens(rec: Recording) -> list[dict[str, Any]]:
    """Per vehicle that re-opened its Zenoh session: how many times (the ``zenoh_reopen``
    rows of events.csv, or its last status's count if that is more: re-opens before its
    first status) and when (s since the recording started, the rows' times)."""
    ev = rec.events
    at: dict[int, list[float]] = {}
    if ev.size and ev.dtype.names is not None and "state" in ev.dtype.names:
        for r in ev[ev["state"].astype(str) == REOPEN_EVENT]:
            at.setdefault(int(r["vehicle"]), []).append(float(r["t"]))
    counted: dict[int, int] = {}
    for vid, st in rec.meta.get("final_status", {}).items():
        n = st.get("zenoh_reopens", 0) if isinstance(st, dict) else 0
        if isinstance(n, int) and n > 0 and str(vid).isdigit():
            counted[int(vid)] = n
    return [
        {"vehicle": v, "count": max(len(at.get(v, [])), counted.get(v, 0)),
         "at_s": sorted(at.get(v, []))}
        for v in sorted(set(at) | set(counted))
    ]  # fmt: skip


def sensed_table(rec: Recording, tr: Trajectory, t0: float) -> list[dict[str, Any]]:
    """Per sensed obstacle: who shared it first and when (s from forming), when the last
    vehicle came to know it (NaN: one never did) and how many of the flight's knew it."""
    if tr.sensed_seen is None:
        return []
    heard = {int(o["id"]): o for o in rec.meta.get("sensed_obstacles", [])}
    out = []
    for j, oid in enumerate(sensed_ids(rec)):
        col = tr.sensed_seen[:, j]
        known = np.isfinite(col)
        first = int(np.argmin(col)) if known.any() else None
        vehicles = np.unique(rec.states["vehicle"])
        out.append({
            "id": oid,
            "first_by": None if first is None else int(vehicles[first]),
            "first_known_s": float(col.min()) if known.any() else math.nan,
            "all_known_s": float(col.max()) if known.all() else math.nan,
            "known_by": int(known.sum()),
            "vehicles": len(col),
            "geometry": heard.get(oid) or _mission_geometry(rec, oid),
        })  # fmt: skip
    return out


def _mission_geometry(rec: Recording, oid: int) -> dict[str, Any] | None:
    obstacles = rec.mission.obstacles
    if 0 <= oid < len(obstacles):
        return obstacles[oid].model_dump(mode="json", exclude={"sensed"})
    return None


def sensed_notes(rows: list[dict[str, Any]]) -> list[tuple[tuple[float, float], str]]:
    """Map labels for the sensed obstacles: "sensed 1: vehicle 3 at 9.5 s, all at 9.9 s"."""
    out = []
    for r in rows:
        g = r["geometry"] or {}
        at = g.get("centre") or (g.get("points") or [None])[0]
        if at is None or r["first_by"] is None:
            continue
        text = f"sensed {r['id']}: vehicle {r['first_by']} at {r['first_known_s']:.1f} s"
        if math.isfinite(r["all_known_s"]):
            text += f", all at {r['all_known_s']:.1f} s"
        out.append(((float(at[0]), float(at[1])), text))
    return out


def _sensed_section(rows: list[dict[str, Any]]) -> list[str]:
    if not rows:
        return []
    return [
        "## Sensed obstacles",
        "",
        "Obstacles off the map, as the vehicles shared them on `swarm/<s>/sensed/<id>` (times "
        "in s since forming began; drawn in the maps with the map's obstacles).",
        "",
        "| id | obstacle | first shared by | at | known to | all knew at |",
        "|---|---|---|---|---|---|",
        *(
            f"| {r['id']} | {describe(r['geometry'])} | "
            f"{'-' if r['first_by'] is None else 'vehicle ' + str(r['first_by'])} | "
            f"{_fmt(r['first_known_s'], ' s', 1)} | {r['known_by']} of {r['vehicles']} | "
            f"{_fmt(r['all_known_s'], ' s', 1)} |"
            for r in rows
        ),
        "",
    ]


def _faults_section(found: list[dict[str, Any]]) -> list[str]:
    if not found:
        return ["## Faults", "", "None: no companion process ended during the flight.", ""]
    return [
        "## Faults",
        "",
        "Companion processes that ended during the flight, as the launcher saw them (times in "
        "s since the recording started).",
        "",
        "| t | vehicle | event | detail |",
        "|---|---|---|---|",
        *(f"| {f['t']:.1f} | {f['vehicle']} | {f['kind']} | {f['detail']} |" for f in found),
        "",
    ]


def _reopens_section(rows: list[dict[str, Any]]) -> list[str]:
    if not rows:
        return ["## Zenoh session re-opens", "", "None: no companion re-opened its session.", ""]
    return [
        "## Zenoh session re-opens",
        "",
        "A companion re-opens its Zenoh session when a vehicle that holds its presence stays "
        "silent to it alone (docs/reliability.md); when the recorder first heard of each from "
        "its status (s since the recording started).",
        "",
        "| vehicle | re-opens | at s |",
        "|---|---|---|",
        *(
            f"| {r['vehicle']} | {r['count']} | "
            f"{', '.join(f'{t:.1f}' for t in r['at_s']) or 'before its first status'} |"
            for r in rows
        ),
        "",
    ]


def _fmt(value: Any, unit: str = "", digits: int = 2) -> str:
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}" if math.isfinite(value) else "n/a"
    return f"{value}{unit}"


OVERRUN_WARN = 0.01  # of ticks: more overran, the host did not keep the companions in time


def host_warning(m: dict[str, Any]) -> str | None:
    """A warning when the companions' loops overran on more than :data:`OVERRUN_WARN` of
    their ticks: the shape figures then measure the host's load as much as the law."""
    ticks = m.get("loop_ticks", 0)
    share = m.get("loop_overruns", 0) / ticks if ticks else 0.0
    if share <= OVERRUN_WARN:
        return None
    return (
        f"The host did not keep the companions in real time: {share:.1%} of their ticks "
        f"overran (more than {OVERRUN_WARN:.0%}); the shape figures measure its load too"
    )


def cut_warning(m: dict[str, Any]) -> str | None:
    """A warning when the recording has no end mark (``ended_t``): its recorder never
    finished it (killed, crashed, the machine off), so it ends wherever it was cut."""
    if m.get("ended_t") is not None:
        return None
    return (
        "The recording has no end mark: whatever recorded it (`swarm fleet`, `swarm record`) "
        f"did not finish it (killed or crashed), so its figures stop at its last row, "
        f"{m['recorded_s']:.0f} s, and the companions' last statuses are missing"
    )


def outcome_text(m: dict[str, Any]) -> str:
    """How the launcher ended the flight, for one Markdown table cell."""
    o = m.get("outcome")
    if not o:
        return "not recorded"
    verdict = "interrupted" if o.get("interrupted") else "succeeded" if o["success"] else "failed"
    reason = " ".join(str(o["reason"]).split()).replace("|", "\\|")
    return f"{verdict}: {reason}"


def summary(m: dict[str, Any], rec: Recording, figures: list[str]) -> str:
    """A short Markdown report of one flight."""
    th = rec.thresholds
    meta = rec.meta
    rows = [
        ("the launcher's outcome", outcome_text(m)),
        ("vehicles", _fmt(m["vehicles"])),
        ("formed", f"{m['formed']} (gap CV ≤ {th.formed_gap_cv}, radius RMS ≤ "
                   f"{th.formed_radius_rms} R for {th.dwell:g} s)"),
        ("time to form", f"{_fmt(m['time_to_form_s'], ' s', 1)} "
                         f"({_fmt(m['form_ratio'])} × T* = {_fmt(m['tstar_s'], ' s', 1)})"),
        ("arrived", f"{m['arrived']} at {_fmt(m['arrival_time_s'], ' s', 1)}"),
        ("transit gap CV (max / p95)",
         f"{_fmt(m['transit_gap_cv_max'], '', 3)} / {_fmt(m['transit_gap_cv_p95'], '', 3)}"),
        ("transit radius RMS, max", _fmt(m["transit_radius_rms_max_rel"] * 100, " % of R", 1)),
        ("centroid to path (max / RMS)",
         f"{_fmt(m['transit_centroid_path_error_max_m'], ' m')} / "
         f"{_fmt(m['transit_centroid_path_error_rms_m'], ' m')}"),
        ("minimum separation", f"{_fmt(m['min_separation_m'], ' m')} "
                               f"(safety distance {meta['safety_distance_m']} m)"),
        ("connectivity λ2 (min / formed)",
         f"{_fmt(m['lambda2_min'])} / {_fmt(m['lambda2_formed'])}"),
        ("time per waypoint (median / max)",
         f"{_fmt(m['time_per_waypoint_median_s'], ' s', 1)} / "
         f"{_fmt(m['time_per_waypoint_max_s'], ' s', 1)}"),
        ("loop overruns, rejected messages",
         f"{m['loop_overruns']} of {m['loop_ticks']} ticks, {m['rejected_messages']}"),
        ("states sent per tick", _fmt(m.get("states_per_tick", math.nan))),
        ("neighbours' states lost on the way",
         _fmt(m.get("states_missed_share", math.nan) * 100, " %", 2)),
        ("Zenoh session re-opens", _fmt(sum(r["count"] for r in m.get("zenoh_reopens", [])))),
    ]  # fmt: skip
    lines = [
        f"# Flight report: swarm `{meta['swarm']}`",
        "",
        f"Recorded {meta.get('started_utc', '?')}; {m['recorded_s']:.0f} s, forming began "
        f"at {m['forming_started_s']:.1f} s (times below count from then). "
        "Maps are drawn north up, east to the right, in metres of the swarm frame.",
        "",
        *(line for w in (cut_warning(m), host_warning(m)) if w for line in (f"**{w}**", "")),
        "| metric | value |",
        "|---|---|",
        *(f"| {k} | {v} |" for k, v in rows),
        "",
        *_faults_section(m.get("faults", [])),
        *_reopens_section(m.get("zenoh_reopens", [])),
        *_sensed_section(m.get("sensed_obstacles", [])),
        *(f"![{name}]({name})" for name in figures),
        "",
    ]
    return "\n".join(lines)


def main(folder: str, out: str, animate: bool) -> int:
    try:
        m = build(FsPath(folder), FsPath(out), animate)
    except (OSError, ValueError, KeyError) as err:
        print(f"swarm report: {folder}: not a usable recording: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}/report.md: formed {m['formed']}, arrived {m['arrived']}")
    return 0 if m["formed"] and m["arrived"] else 1
