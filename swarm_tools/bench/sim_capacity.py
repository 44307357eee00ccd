"""How many vehicles one simulator process keeps in real time (issue 3 §7).

    python -m swarm_tools.bench.sim_capacity [--sizes 50,100,200,244] [--seconds 10]
        [--workers 1,2] [--base-port 24500]

Each fleet runs the PX4 persona at 50 Hz physics with its default telemetry (the API link's
onboard rates and the GCS link's normal rates), wire tap off, for ``--seconds`` of wall
time. A separate sink process listens on every API port and on the GCS port and drains
what arrives, so the simulator pays the real cost of sending. The simulator binds
127.0.0.1 and the sink 127.0.0.2, both from ``--base-port`` (500 port numbers: 244
vehicles' API and GCS ports). Reported per size: the ratio
of simulated to wall time, the share of physics steps that started late, the simulator's
CPU (fraction of one core) and CPU per vehicle, and messages sent per second.

Below each row, unless ``--no-step-stats``: each loop's step-time table
(:mod:`sim_bridge.step_stats`: step wall and CPU time, time off CPU, wake-up overshoot, CPU
between steps, p50/p90/p99/max against the 20 ms budget; what the late steps had in common;
Python's collections per generation).

``--sink-nice 19`` lowers the sink's priority, so that the simulator's steps compete less
with the load generator for the two cores (the sink still drains every port: it needs far
less than the core left over).

``--workers 1,2`` runs every size once per worker count, side by side (A/B in one run):
1 is today's single process, K > 1 the fleet sharded over K worker processes
(:mod:`sim_bridge.sharded`), its CPU summed over the workers and the parent, its
simulated ÷ wall time the slowest worker's.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import selectors
import socket
import time
from pathlib import Path
from typing import Any

from sim_bridge.config import FleetConfig
from sim_bridge.fleet import Fleet
from sim_bridge.sharded import ShardedFleet
from sim_bridge.shards import plan_shards
from sim_bridge.step_stats import StepStats
from sim_bridge.step_stats import table as step_table
from swarm_common.gc_tuning import freeze_after_start

BASE = 24500  # ports BASE..BASE+499 on two loopback addresses
SIM_ADDR, SINK_ADDR = "127.0.0.1", "127.0.0.2"


def _sink(ports: list[int], stop: Any, counts: Any, nice: int = 0) -> None:
    if nice:
        os.nice(nice)
    sel = selectors.DefaultSelector()
    socks = []
    for port in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.bind((SINK_ADDR, port))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        socks.append(s)
    n = 0
    while not stop.is_set():
        for key, _ in sel.select(timeout=0.1):
            sock: socket.socket = key.fileobj  # type: ignore[assignment]
            try:
                while True:
                    sock.recv(4096)
                    n += 1
            except BlockingIOError:
                pass
    counts.value = n
    for s in socks:
        s.close()


async def _measure(cfg: FleetConfig, seconds: float, step_stats: bool) -> dict[str, Any]:
    fleet = Fleet(cfg, log=lambda s: None)
    await fleet.start()
    freeze_after_start()  # as `swarm sim` does
    if step_stats:
        fleet.step_stats = StepStats(fleet.dt / cfg.speed, gc_times=True)
    stop = asyncio.Event()
    cpu0, wall0 = time.process_time(), time.monotonic()
    task = asyncio.create_task(fleet.run(stop))
    await asyncio.sleep(seconds)
    stop.set()
    await task
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    await fleet.close()
    steps = []
    if fleet.step_stats is not None:
        fleet.step_stats.close()
        steps = [fleet.step_stats.summary()]
    return {
        "steps": steps,
        "sim_over_wall": fleet.sim_time() / wall,
        "late_step_fraction": fleet.overruns / max(fleet.ticks, 1),
        "cpu_cores": cpu / wall,
        "cpu_per_vehicle_pct_core": 100 * cpu / wall / cfg.vehicles,
    }


async def _measure_sharded(
    cfg: FleetConfig, seconds: float, workers: int, step_stats: bool
) -> dict[str, Any]:
    shards = plan_shards(cfg.vehicles, workers)
    fleet = ShardedFleet(cfg, shards, lambda s: None, False, step_stats)
    await fleet.start()
    cpu0, wall0 = time.process_time(), time.monotonic()
    await asyncio.sleep(seconds)
    await fleet.close()
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    st = list(fleet.stats.values())
    if len(st) != workers:
        raise RuntimeError(f"only {len(st)} of {workers} workers reported")
    cores = (cpu + sum(s["cpu_s"] for s in st)) / wall
    return {
        "sim_over_wall": min(s["sim_time"] / s["wall_s"] for s in st),
        "late_step_fraction": sum(s["overruns"] for s in st) / max(sum(s["ticks"] for s in st), 1),
        "cpu_cores": cores,
        "cpu_per_vehicle_pct_core": 100 * cores / cfg.vehicles,
        "worker_late_fractions": [s["overruns"] / max(s["ticks"], 1) for s in st],
        "worker_cores": [s["cpu_s"] / s["wall_s"] for s in st],
        "steps": [s["steps"] for s in st if "steps" in s],
    }


def run_size(
    n: int, seconds: float, workers: int = 1, base: int = BASE, step_stats: bool = True,
    sink_nice: int = 0,
) -> dict[str, Any]:  # fmt: skip
    api_remote = [base + i for i in range(n)]
    gcs_remote = base + 499
    stop = mp.get_context("spawn").Event()
    counts = mp.get_context("spawn").Value("q", 0)
    sink = mp.get_context("spawn").Process(
        target=_sink, args=([*api_remote, gcs_remote], stop, counts, sink_nice)
    )
    sink.start()
    time.sleep(1.0)
    try:
        cfg = FleetConfig(
            vehicles=n, persona="px4", ready_after=0.0, tap={"capacity": 0},
            ports={"bind": SIM_ADDR, "host": SINK_ADDR, "api_local": base, "api_remote": base,
                   "gcs_local": base + 250, "gcs_remote": gcs_remote},
        )  # fmt: skip
        if workers > 1:
            result: dict[str, Any] = asyncio.run(
                _measure_sharded(cfg, seconds, workers, step_stats)
            )
        else:
            result = asyncio.run(_measure(cfg, seconds, step_stats))
    finally:
        stop.set()
        sink.join(10)
        if sink.is_alive():
            sink.kill()
    result["messages_per_s"] = counts.value / seconds
    result["vehicles"] = n
    result["workers"] = workers
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="50,100,200,244")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--workers", default="1", help="worker counts to compare, e.g. 1,2")
    ap.add_argument("--base-port", type=int, default=BASE, help="ports base..base+499")
    ap.add_argument("--no-step-stats", action="store_true", help="no step-time tables")
    ap.add_argument(
        "--sink-nice", type=int, default=0, help="the sink's niceness (19: it yields the CPU)"
    )
    args = ap.parse_args()
    rows = []
    print(
        f"{'vehicles':>8} {'workers':>7} {'sim/wall':>9} {'late steps':>10} {'CPU (cores)':>11} "
        f"{'CPU/vehicle':>12} {'msgs/s':>9}"
    )
    counts = [int(x) for x in args.workers.split(",")]
    for n, k in ((int(x), k) for x in args.sizes.split(",") for k in counts):
        r = run_size(n, args.seconds, k, args.base_port, not args.no_step_stats, args.sink_nice)
        rows.append(r)
        print(
            f"{n:>8} {k:>7} {r['sim_over_wall']:>9.3f} {100 * r['late_step_fraction']:>9.1f}% "
            f"{r['cpu_cores']:>11.2f} {r['cpu_per_vehicle_pct_core']:>10.2f} % "
            f"{r['messages_per_s']:>9.0f}",
            flush=True,
        )
        for w, st in enumerate(r["steps"]):
            print(step_table(f"  loop {w}" if k > 1 else "  loop", st), flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"cpus": os.cpu_count(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
