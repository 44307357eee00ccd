"""Speed of the law: one vehicle's tick against neighbour count, and simulator steps/s.

    python -m swarm_tools.bench.law_speed [--json FILE] [--compare OTHER.py]

Reports percentiles of single-call wall time (µs) for the daemon's case (B = 1) and the
offline simulator's steps per second for whole swarms: the paper's disc (everyone within
Rc) and big swarms heard in part (R so the chord is 2 × the safety distance, Rc = 30 m),
the latter with the spatial index and, at N = 500, the all-pairs views side by side.
``--compare`` also times the ``distributed_step`` of another copy of
``companion/law/distributed.py`` (an older commit's, written outside the repository) in the
same process, interleaved in blocks with this one, so that a noisy machine slows both alike.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from companion.law import (
    DistributedParams,
    Egos,
    LawState,
    Neighbours,
    RingTarget,
    distributed_step,
)
from companion.mission.spec import LinePathSpec, MissionSpec
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import run

Step = Callable[[Egos, Neighbours, RingTarget, LawState, DistributedParams, float], Any]
_BLOCK = 100  # calls of one implementation before switching to the other


def tick_times(
    neighbours: int, calls: int, seed: int = 0, steps: tuple[Step, ...] = (distributed_step,)
) -> list[np.ndarray]:
    """Wall time (µs) of ``calls`` single-vehicle ticks with ``neighbours`` heard, for each
    of ``steps``, taking turns in blocks (the order alternating) on the same inputs."""
    rng = np.random.default_rng(seed)
    params = DistributedParams(radius=150.0, comm_range=1e6, a_max=3.0, safety_distance=5.0)
    angles = np.sort(rng.uniform(0, 2 * np.pi, neighbours + 1))
    ring = 150.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1) + rng.normal(
        0, 2, (neighbours + 1, 2)
    )
    egos = Egos(ring[:1], np.zeros((1, 2)), np.array([0]))
    nbrs = Neighbours(
        ring[None, 1:],
        np.zeros((1, neighbours, 2)),
        np.arange(1, neighbours + 1)[None],
        np.ones((1, neighbours), dtype=bool),
    )
    target = RingTarget(np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([neighbours + 1]))
    state = LawState.initial(1)
    for step in steps:
        for _ in range(50):  # warm-up
            step(egos, nbrs, target, state, params, 0.05)
    out = [np.empty(calls) for _ in steps]
    clock = time.perf_counter_ns
    for start in range(0, calls, _BLOCK):
        turn = list(range(len(steps)))
        for s in turn if (start // _BLOCK) % 2 == 0 else turn[::-1]:
            step, times = steps[s], out[s]
            for i in range(start, min(start + _BLOCK, calls)):
                t0 = clock()
                step(egos, nbrs, target, state, params, 0.05)
                times[i] = (clock() - t0) / 1000.0
    return out


def load_step(path: Path) -> Step:
    """``distributed_step`` of the module at ``path`` (imported under a name of its own)."""
    spec = importlib.util.spec_from_file_location(f"law_speed_other_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # numba's disk cache finds the module again by name
    spec.loader.exec_module(module)
    step: Step = module.distributed_step
    return step


def _percentiles(t: np.ndarray) -> dict[int, float]:
    return {q: float(np.percentile(t, q)) for q in (50, 90, 99)}


def sim_steps_per_second(n: int, steps: int) -> float:
    """Offline simulator steps per second for a swarm of ``n`` (distributed mode, dt = 1 s)."""
    cfg = FormationSimConfig(
        n=n,
        dt=1.0,
        max_time=float(steps),
        start={"size": max(100.0, 8.0 * n**0.5)},
        missions={"line": MissionSpec(path=LinePathSpec())},
    )
    t0 = time.perf_counter()
    tr = run(cfg, "line", cfg.missions["line"], seed=0)
    return len(tr.time) / (time.perf_counter() - t0)


def big_swarm_steps_per_second(n: int, steps: int, all_pairs: bool = False) -> float:
    """Steps per second of a swarm too big for everyone to hear everyone: ring radius so the
    chord is 2 × the 5 m safety distance, Rc = 30 m, starts in a box of side 20·√N."""
    cfg = FormationSimConfig(
        n=n,
        dt=1.0,
        max_time=float(steps),
        start={"size": 20.0 * n**0.5},
        distributed={"radius": max(150.0, 5.0 / math.sin(math.pi / n)), "comm_range": 30.0},
        missions={"line": MissionSpec(path=LinePathSpec())},
    )
    t0 = time.perf_counter()
    tr = run(cfg, "line", cfg.missions["line"], seed=0, all_pairs=all_pairs)
    return len(tr.time) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="also write the figures here")
    ap.add_argument("--calls", type=int, default=3000)
    ap.add_argument("--compare", type=Path, help="another distributed.py to time side by side")
    args = ap.parse_args()
    steps: tuple[Step, ...] = (distributed_step,)
    if args.compare:
        steps += (load_step(args.compare),)
    result: dict[str, Any] = {"tick_us": {}, "sim_steps_per_s": {}}
    if args.compare:
        result["compare"] = {"file": str(args.compare), "tick_us": {}}
        print(f"law tick, one vehicle (µs): this code | {args.compare}, interleaved")
        print("                 neighbours   p50    p90    p99 |   p50    p90    p99")
    else:
        print("law tick, one vehicle (µs):  neighbours   p50    p90    p99")
    for k in (5, 25, 100, 250):
        times = tick_times(k, args.calls, steps=steps)
        p = _percentiles(times[0])
        result["tick_us"][k] = p
        line = f"                             {k:>6}  {p[50]:6.1f} {p[90]:6.1f} {p[99]:6.1f}"
        if args.compare:
            o = _percentiles(times[1])
            result["compare"]["tick_us"][k] = o
            line = f"{line[13:]} | {o[50]:6.1f} {o[90]:6.1f} {o[99]:6.1f}"
        print(line, flush=True)
    print("offline simulator:  N   steps/s  (vehicle-ticks/s)")
    for n, steps_ in ((25, 400), (100, 150), (500, 20)):
        sps = sim_steps_per_second(n, steps_)
        result["sim_steps_per_s"][n] = sps
        print(f"                  {n:>4}  {sps:8.1f}  ({sps * n:,.0f})")
    print("big swarms (Rc = 30 m):  N   index steps/s   all-pairs steps/s")
    result["big_swarm_steps_per_s"] = {}
    for n, steps_, pairs in ((500, 200, True), (2000, 30, False)):
        row = {"index": big_swarm_steps_per_second(n, steps_)}
        if pairs:
            row["all_pairs"] = big_swarm_steps_per_second(n, steps_ // 10, all_pairs=True)
        result["big_swarm_steps_per_s"][n] = row
        other = f"{row['all_pairs']:8.1f}" if pairs else "       -"
        print(f"                     {n:>5}  {row['index']:8.1f}        {other}", flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
