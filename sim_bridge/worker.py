"""One simulator worker process: a slice of the fleet on its own event loop.

Started by :class:`sim_bridge.sharded.ShardedFleet` (multiprocessing, spawn). It talks to the
parent over one pipe: it sends ``("ready", w, pid)``, ``("all_ready", w, t)``, ``("behind", w,
behind_s, t)``, ``("reply", id, reply)``, ``("stats", w, stats)`` or ``("fatal", w, code,
message)``; it receives ``("control", id, request)`` and ``("stop",)``. The pipe closing
(the parent gone) stops it too. SIGINT is ignored (the parent stops its workers); SIGTERM
stops it.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
import time
from multiprocessing.connection import Connection
from typing import Any

from sim_bridge.config import FleetConfig
from sim_bridge.fleet import BindError, Fleet, control_request
from sim_bridge.shards import Shard
from sim_bridge.step_stats import StepStats
from swarm_common.gc_tuning import freeze_after_start
from swarm_common.mavlink_signing import SigningKeyError


def worker_main(
    cfg: FleetConfig, shard: Shard, conn: Connection, logs: bool = True, step_stats: bool = False
) -> None:
    """Process entry point; exit status 0 after a stop, 2 when the slice cannot start.
    ``logs``: print the fleet's lines, prefixed with the worker; ``step_stats``: time every
    step and collection (:mod:`sim_bridge.step_stats`), in the final stats as ``steps``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(asyncio.run(_serve(cfg, shard, conn, logs, step_stats)))


def _prefixed(label: str, line: str) -> str:
    """``sim: x`` → ``sim w1 v122-243: x``: merged logs say which worker spoke."""
    return f"sim {label}: {line.removeprefix('sim: ')}"


async def _serve(
    cfg: FleetConfig, shard: Shard, conn: Connection, logs: bool, step_stats: bool
) -> int:
    w = shard.worker

    def log(line: str) -> None:
        if logs:
            print(_prefixed(shard.label, line), flush=True)

    fleet = Fleet(
        cfg.model_copy(update={"control_port": None}),
        log=log,
        shard=shard.vehicles,
        line_buffered_tap=True,
    )
    fleet.behind_hook = lambda behind, t: conn.send(("behind", w, behind, t))
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    loop.add_signal_handler(signal.SIGTERM, stop.set)
    try:
        await fleet.start()
    except (BindError, SigningKeyError, ValueError) as err:
        await fleet.close()
        text = f"cannot bind {err.strerror}" if isinstance(err, BindError) else str(err)
        conn.send(("fatal", w, 2, text))
        return 2
    freeze_after_start()
    if step_stats:
        fleet.step_stats = StepStats(fleet.dt / cfg.speed, gc_times=True)
    loop.add_reader(conn.fileno(), _on_parent, fleet, conn, stop)
    conn.send(("ready", w, os.getpid()))
    cpu0, wall0 = time.process_time(), time.monotonic()
    watch = asyncio.create_task(_watch_ready(fleet, conn, w, stop))
    try:
        await fleet.run(stop)
    finally:
        watch.cancel()
        loop.remove_reader(conn.fileno())
        await fleet.close()
    stats: dict[str, Any] = {
        "ticks": fleet.ticks, "overruns": fleet.overruns, "sim_time": fleet.sim_time(),
        "behind_s": fleet.behind_s, "cpu_s": time.process_time() - cpu0,
        "wall_s": time.monotonic() - wall0,
    }  # fmt: skip
    if fleet.step_stats is not None:
        fleet.step_stats.close()
        stats["steps"] = fleet.step_stats.summary()
    with contextlib.suppress(OSError):  # the parent may be gone
        conn.send(("stats", w, stats))
    return 0


def _on_parent(fleet: Fleet, conn: Connection, stop: asyncio.Event) -> None:
    """A message from the parent, or its end of the pipe closed."""
    try:
        while conn.poll():
            msg: Any = conn.recv()
            if msg[0] == "control":
                conn.send(("reply", msg[1], control_request(fleet, msg[2])))
            elif msg[0] == "stop":
                stop.set()
    except (EOFError, OSError):
        stop.set()
        asyncio.get_running_loop().remove_reader(conn.fileno())


async def _watch_ready(fleet: Fleet, conn: Connection, w: int, stop: asyncio.Event) -> None:
    while fleet.all_ready_at is None and not stop.is_set():
        await asyncio.sleep(0.1)
    if fleet.all_ready_at is not None:
        conn.send(("all_ready", w, fleet.all_ready_at))
