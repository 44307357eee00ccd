"""Where one event's latency goes, from the latency benchmark's records (pure: no I/O).

An event is a pose change at A's autopilot at ``t0``; its chain, all on one host's
CLOCK_MONOTONIC:

    report   the first position report A's autopilot sent after ``t0`` (the simulator's)
    a        A's publish of the moved pose: the ``stamp`` of the state B judged urgent
    look     B judged that state urgent (B's look at the bus: Zenoh, B's wake-up, the watch
             window and the look gap :data:`companion.urgency.LOOK_GAP`)
    hold     B's early tick started (``early_tick_at``: never within ``MIN_SPACING`` of the
             tick before)
    tick     B's tick ended (its setpoint sent)

Each component is the time from the step before. A detecting tick with no urgent judgement
on record (periodic ticks only; a state that came outside the watch window or after an
early tick) has ``wait`` instead: from the report to B's tick.
"""

from __future__ import annotations

from typing import Any

import numpy as np

COMPONENTS = ("report", "a", "look", "hold", "tick", "wait", "total")


def detections(
    events: list[float], ticks: list[dict[str, Any]], threshold: float, period: float = 0.05
) -> list[int | None]:
    """For each event, the index of the first tick after it whose command moved by more
    than ``threshold`` per control period (None: none within 0.5 s): an early tick steps
    over less than a period (its command may change by ``a_max·dt`` only), so each tick's
    change is scaled by ``period / dt`` of that tick."""
    if not ticks:
        return [None] * len(events)
    t = np.array([r["t"] for r in ticks])
    cmd = np.array([r["cmd_law"][:2] if r["cmd_law"] else [np.nan, np.nan] for r in ticks])
    step = np.r_[period, np.clip(np.diff(t), 1e-3, period)]
    jump = np.r_[0.0, np.hypot(*np.diff(cmd, axis=0).T)] * period / step
    out: list[int | None] = []
    for t0 in events:
        after = np.flatnonzero((t > t0) & (jump > threshold))
        out.append(int(after[0]) if after.size and t[after[0]] - t0 < 0.5 else None)
    return out


def tick_end(r: dict[str, Any]) -> float:
    """When a tick's setpoint had left: its start plus its duration."""
    return float(r["t"]) + float(r.get("dur_ms", 0.0)) / 1000.0


def breakdown(
    t0: float, reports: list[float], ticks: list[dict[str, Any]], j: int
) -> dict[str, Any]:
    """One event's chain (ms per component, see the module doc): ``reports`` the times A's
    autopilot sent a position report (sorted), ``j`` the detecting tick of B's ``ticks``."""
    r = ticks[j]
    start, end = float(r["t"]), tick_end(r)
    sent = next((s for s in reports if s > t0), None)
    row: dict[str, Any] = {
        "t0": t0, "kind": "early" if r.get("early") else "periodic", "why": r.get("early"),
        "total": (end - t0) * 1e3, "tick": (end - start) * 1e3,
    }  # fmt: skip
    if sent is None or sent > start:
        row["report"] = None  # not seen: the chain is the total
        return row
    row["report"] = (sent - t0) * 1e3
    urgent = r.get("urgent")
    if urgent and sent - 1e-4 <= urgent[0] <= urgent[1] <= start:
        stamp, looked = float(urgent[0]), float(urgent[1])
        row |= {"a": (stamp - sent) * 1e3, "look": (looked - stamp) * 1e3}
        row["hold"] = (start - looked) * 1e3
        row["judged"] = True
    else:
        row["wait"] = (start - sent) * 1e3
        row["judged"] = False
        prev = ticks[j - 1] if j > 0 else None
        row["after_early"] = bool(prev and prev.get("early"))
    return row


def summary(rows: list[dict[str, Any]], reports: list[float]) -> dict[str, Any]:
    """Per component p50/p90/p99/max (ms) over the events that have it, how the events were
    met (early or periodic tick, judged urgent or not), the autopilot's report intervals,
    and the slowest tenth of the events with their chains (where the tail comes from)."""
    out: dict[str, Any] = {}
    for c in COMPONENTS:
        v = np.array([x[c] for x in rows if x.get(c) is not None])
        if v.size:
            out[c] = {
                "n": int(v.size), "p50": round(float(np.percentile(v, 50)), 2),
                "p90": round(float(np.percentile(v, 90)), 2),
                "p99": round(float(np.percentile(v, 99)), 2), "max": round(float(v.max()), 2),
            }  # fmt: skip
    out["kinds"] = {
        "early": sum(1 for x in rows if x["kind"] == "early"),
        "periodic_judged": sum(1 for x in rows if x["kind"] == "periodic" and x.get("judged")),
        "periodic_after_early": sum(1 for x in rows if x.get("after_early")),
        "periodic_other": sum(
            1 for x in rows
            if x["kind"] == "periodic" and not x.get("judged") and not x.get("after_early")
        ),
    }  # fmt: skip
    gaps = np.diff(np.array(sorted(reports))) * 1e3
    if gaps.size:
        out["report_interval_ms"] = {
            "p50": round(float(np.percentile(gaps, 50)), 2),
            "min": round(float(gaps.min()), 2), "max": round(float(gaps.max()), 2),
        }  # fmt: skip
    slow = sorted(rows, key=lambda x: -x["total"])[: max(1, len(rows) // 10)]
    out["tail"] = [
        {k: (round(v, 2) if isinstance(v, float) and k != "t0" else v) for k, v in x.items()}
        for x in slow
    ]
    return out


def table(s: dict[str, Any]) -> list[str]:
    """The summary as printable lines."""
    lines = ["component (ms)     n    p50    p90    p99    max"]
    for c in COMPONENTS:
        if c in s:
            v = s[c]
            lines.append(
                f"{c:<14} {v['n']:>5} {v['p50']:>6.1f} {v['p90']:>6.1f} {v['p99']:>6.1f} "
                f"{v['max']:>6.1f}"
            )
    k = s["kinds"]
    lines.append(
        f"met by: early tick {k['early']}, periodic tick after an urgent judgement "
        f"{k['periodic_judged']}, periodic after an early tick {k['periodic_after_early']}, "
        f"periodic otherwise {k['periodic_other']}"
    )
    if "report_interval_ms" in s:
        g = s["report_interval_ms"]
        lines.append(
            f"A's position reports: interval p50 {g['p50']:.1f} ms (min {g['min']:.1f}, "
            f"max {g['max']:.1f})"
        )
    for x in s["tail"][:5]:
        parts = ", ".join(
            f"{c} {x[c]:.1f}" for c in COMPONENTS if isinstance(x.get(c), float) and c != "total"
        )
        lines.append(f"  slow: {x['total']:.1f} ms ({x['kind']}): {parts}")
    return lines
