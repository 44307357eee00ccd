"""The soak's pure parts: which fault when on which vehicle, separation from tick logs, and
the pass rule.

Schedule: minute k (0-based) has fault ``faults[k % len(faults)]`` at ``60 k + 20`` s after
the fleet formed, on vehicle ``k % vehicles`` (a partition cuts the swarm in two halves and
has no vehicle).

Pass rule (:func:`verdict`), every clause must hold:

* every fault recovered within its minute (every companion again in ``form``/``transit``
  and ticking);
* no two vehicles ever closer than the safety distance (100 ms bins of the tick logs);
* the ring's p95 radius error in the last 15 s of every minute at most ``RING_TOL_M``;
* every process's RSS last ≤ first · ``RSS_GROWTH`` + ``RSS_SLACK_MB``, and its open
  fds last ≤ first + ``FD_SLACK`` (a killed companion's samples are its successor's);
* no companion missing at the end of a minute (all restarted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations, pairwise
from typing import Any

BED_FAULTS = ("kill", "freeze", "loss", "partition")
ALL_BED_FAULTS = (*BED_FAULTS, "telemetry")
VEHICLELESS = {"partition"}
FIRST_AT_S = 20.0  # s into each minute
DURATION_S = {"kill": 0.0, "freeze": 5.0, "loss": 10.0, "partition": 10.0, "telemetry": 5.0}
RING_TOL_M = 2.0
RSS_GROWTH = 1.2
RSS_SLACK_MB = 10.0
FD_SLACK = 5

# name -> (s, RSS MB, fds[, CPU s]): the CPU time since the process started (older soaks: none)
Samples = dict[str, list[tuple[float, ...]]]


@dataclass(frozen=True)
class Planned:
    """One fault of the schedule: ``at_s`` after the fleet formed."""

    minute: int  # 1-based, as the table shows it
    kind: str
    vehicle: int | None
    at_s: float
    duration_s: float


def schedule(minutes: int, vehicles: int, faults: tuple[str, ...] = BED_FAULTS) -> list[Planned]:
    """One fault a minute, the kinds in turn, each on the next vehicle."""
    if vehicles < 1 or not faults:
        raise ValueError("a schedule needs a vehicle and a fault kind")
    unknown = [f for f in faults if f not in DURATION_S]
    if unknown:
        raise ValueError(f"unknown fault kinds {unknown}")
    out = []
    for k in range(minutes):
        kind = faults[k % len(faults)]
        vehicle = None if kind in VEHICLELESS else k % vehicles
        out.append(Planned(k + 1, kind, vehicle, 60.0 * k + FIRST_AT_S, DURATION_S[kind]))
    return out


def min_separation(logs: list[list[dict[str, Any]]], t0: float, t1: float) -> float:
    """The smallest horizontal distance between two vehicles in [t0, t1], in 100 ms bins of
    their tick logs (pairs that both logged in a bin; NaN: no such pair)."""
    bins: dict[int, dict[int, tuple[float, float]]] = {}
    for v, records in enumerate(logs):
        for r in records:
            if t0 <= r["t"] <= t1 and r.get("own"):
                bins.setdefault(round(r["t"] * 10), {})[v] = (r["own"][0], r["own"][1])
    best = math.inf
    for by_vehicle in bins.values():
        for a, b in combinations(by_vehicle.values(), 2):
            best = min(best, math.hypot(a[0] - b[0], a[1] - b[1]))
    return best if math.isfinite(best) else math.nan


def resources_ok(samples: Samples) -> list[str]:
    """The processes whose RSS or fds grew past the rule (first → last)."""
    bad = []
    for name, xs in samples.items():
        live = [x for x in xs if x[2] >= 0 and math.isfinite(x[1])]
        if len(live) < 2:
            continue
        (rss0, fd0), (rss1, fd1) = live[0][1:3], live[-1][1:3]
        if rss1 > rss0 * RSS_GROWTH + RSS_SLACK_MB:
            bad.append(f"{name} RSS {rss0:.0f} → {rss1:.0f} MB")
        if fd1 > fd0 + FD_SLACK:
            bad.append(f"{name} fds {fd0} → {fd1}")
    return bad


def cpu_percent(xs: list[tuple[float, ...]]) -> float:
    """A process's mean CPU share over its samples, % of one core (NaN: fewer than two CPU
    readings). A CPU time that fell is a successor's (a restarted companion), counted from 0."""
    live = [(x[0], x[3]) for x in xs if len(x) > 3 and math.isfinite(x[3])]
    if len(live) < 2 or live[-1][0] <= live[0][0]:
        return math.nan
    used = sum(b if b < a else b - a for (_, a), (_, b) in pairwise(live))
    return 100.0 * used / (live[-1][0] - live[0][0])


def verdict(rows: list[dict[str, Any]], samples: Samples, safety_m: float) -> list[str]:
    """Why the soak failed (empty: PASS), by the rule in the module's docstring."""
    why = []
    for r in rows:
        m = r["minute"]
        if r.get("recovered_s") is None:
            why.append(f"minute {m}: {r['fault']} not recovered")
        sep = r.get("min_separation_m", math.nan)
        if math.isfinite(sep) and sep < safety_m:
            why.append(f"minute {m}: separation {sep:.2f} m < {safety_m:g} m")
        ring = r.get("ring_p95_m", math.nan)
        if not math.isfinite(ring) or ring > RING_TOL_M:
            why.append(f"minute {m}: ring p95 {ring:.2f} m > {RING_TOL_M:g} m")
        if r.get("missing"):
            why.append(f"minute {m}: companions {r['missing']} not running")
    if not rows:
        why.append("no fault was flown")
    return why + resources_ok(samples)
