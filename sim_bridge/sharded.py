"""The fleet sharded over worker processes, the parent supervising (``swarm sim --workers``).

Each worker (:mod:`sim_bridge.worker`) hosts a slice of the vehicles with their own ports,
so a MAVLink client cannot tell. The parent owns the control port and relays each request
to the worker hosting the vehicle (``status`` to all, merged), merges the workers'
"running behind" reports (per worker and in total), and watches them: a worker that ends
while the fleet runs stops the fleet; one that failed (non-zero status) is reported in
:attr:`ShardedFleet.failed`, one stopped by a signal (status 0) is not.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import multiprocessing as mp
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any

from sim_bridge.config import FleetConfig
from sim_bridge.control import ControlGuard
from sim_bridge.fleet import BindError
from sim_bridge.shards import Shard, owner
from sim_bridge.worker import worker_main


class WorkerFailedError(RuntimeError):
    """A worker could not start its slice (``code``: its exit status)."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


class ShardedFleet:
    """``await start()``, ``await run(stop)``, ``await close()``, as :class:`Fleet`."""

    def __init__(
        self,
        cfg: FleetConfig,
        shards: list[Shard],
        log: Callable[[str], None] = print,
        worker_logs: bool = True,
        step_stats: bool = False,
    ) -> None:
        """``worker_logs``: the workers print their own lines (prefixed) to stdout;
        ``step_stats``: each worker times its steps (its :attr:`stats` gain ``steps``)."""
        self.cfg, self.shards, self.log = cfg, shards, log
        self.worker_logs = worker_logs
        self.step_stats = step_stats
        self.failed: str | None = None  # why the fleet stopped on its own
        self.stats: dict[int, dict[str, Any]] = {}
        self.behind: dict[int, float] = {s.worker: 0.0 for s in shards}
        self._procs: dict[int, BaseProcess] = {}
        self._conns: dict[int, Connection] = {}
        self._ready: dict[int, float] = {}
        self._started: asyncio.Future[None] | None = None
        self._replies: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._ids = itertools.count()
        self._closing = False
        self._ended = False  # a worker ended on its own
        self._stop: asyncio.Event | None = None
        self._control: asyncio.DatagramTransport | None = None
        self.control: ControlGuard | None = None  # the control port's guard, once bound

    async def start(self) -> None:
        """Bind the control port, start every worker, wait until each is ready. Raises
        :class:`BindError` or :class:`WorkerFailedError` (every worker stopped)."""
        loop = asyncio.get_running_loop()
        self._started = loop.create_future()
        if self.cfg.control_port is not None:
            local = ("127.0.0.1", self.cfg.control_port)
            self.control, token_path = ControlGuard.open(self.cfg.control_token)
            guard = self.control
            try:
                self._control, _ = await loop.create_datagram_endpoint(
                    lambda: _Control(self, guard), local_addr=local
                )
            except OSError as err:
                raise BindError("udp", local, "control port", err) from err
            self.log(f"sim: control port {local[0]}:{local[1]}, token in {token_path}")
        ctx = mp.get_context("spawn")
        for s in self.shards:
            here, there = ctx.Pipe()
            proc = ctx.Process(
                target=worker_main,
                args=(self.cfg, s, there, self.worker_logs, self.step_stats),
                name=f"sim-{s.label}",
                daemon=True,
            )
            proc.start()
            there.close()
            self._procs[s.worker], self._conns[s.worker] = proc, here
            loop.add_reader(here.fileno(), self._on_worker, s.worker)
            loop.add_reader(proc.sentinel, self._on_exit, s)
        self.log(
            f"sim: {self.cfg.vehicles} vehicle(s) on {len(self.shards)} workers: "
            + ", ".join(s.label for s in self.shards)
        )
        try:
            await self._started
        except BaseException:
            await self.close()
            raise

    async def run(self, stop: asyncio.Event) -> None:
        """Until ``stop`` is set or a worker ends on its own."""
        self._stop = stop
        if self._ended:
            stop.set()
        await stop.wait()

    def _on_worker(self, w: int) -> None:
        conn = self._conns[w]
        try:
            while conn.poll():
                self._handle(conn.recv())
        except (EOFError, OSError):
            asyncio.get_running_loop().remove_reader(conn.fileno())

    def _handle(self, msg: Any) -> None:
        kind, w = msg[0], msg[1]
        assert self._started is not None
        if kind == "ready":
            self._ready[w] = 0.0
            label = next(s.label for s in self.shards if s.worker == w)
            self.log(f"sim: worker {label} running (pid {msg[2]})")
            if len(self._ready) == len(self.shards) and not self._started.done():
                self._started.set_result(None)
        elif kind == "fatal" and not self._started.done():
            self._started.set_exception(WorkerFailedError(msg[2], msg[3]))
        elif kind == "all_ready":
            self._ready[w] = msg[2]
            if all(self._ready.get(s.worker) for s in self.shards):
                t = max(self._ready.values())
                self.log(f"sim: all {self.cfg.vehicles} vehicle(s) ready at t = {t:.1f} s")
        elif kind == "behind":
            self.behind[w] = msg[2]
            self.log(behind_line(self.behind, msg[3]))
        elif kind == "reply" and (fut := self._replies.pop(w, None)) and not fut.done():
            fut.set_result(msg[2])
        elif kind == "stats":
            self.stats[w] = msg[2]

    def _on_exit(self, s: Shard) -> None:
        proc = self._procs[s.worker]
        asyncio.get_running_loop().remove_reader(proc.sentinel)
        proc.join(2)  # the sentinel closes at exit, a moment before it can be reaped
        self._on_worker(s.worker)  # what it said last
        if self._closing:
            return
        self._ended = True
        if proc.exitcode == 0:  # stopped by a signal of its own (SIGTERM to the group)
            self.log(f"sim: worker {s.label} was stopped; stopping the fleet")
            if self._stop is not None:
                self._stop.set()
            return
        why = f"sim: worker {s.label} ended (exit status {proc.exitcode}); stopping the fleet"
        self.log(why)
        self.failed = why
        if self._started is not None and not self._started.done():
            self._started.set_exception(WorkerFailedError(1, why))
        if self._stop is not None:
            self._stop.set()

    async def request(self, req: Any) -> dict[str, Any]:
        """One control request, relayed to the worker(s) concerned and answered merged."""
        try:
            if req.get("status"):
                return merge_status(await self._ask_all(req))
            if req["vehicle"] == "all":
                replies = await self._ask_all(req)
                bad = [r for r in replies if not r.get("ok")]
                return bad[0] if bad else {"ok": True}
            return await self._ask(owner(self.shards, int(req["vehicle"])).worker, req)
        except Exception as exc:  # a bad request is answered, never fatal
            return {"ok": False, "error": str(exc)}

    async def _ask_all(self, req: Any) -> list[dict[str, Any]]:
        return list(await asyncio.gather(*(self._ask(s.worker, req) for s in self.shards)))

    async def _ask(self, w: int, req: Any) -> dict[str, Any]:
        rid = next(self._ids)
        fut: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._replies[rid] = fut
        self._conns[w].send(("control", rid, req))
        return await asyncio.wait_for(fut, 5.0)

    async def close(self, timeout: float = 10.0) -> None:
        """Stop every worker (their final stats kept in :attr:`stats`), then close."""
        self._closing = True
        for conn in self._conns.values():
            with contextlib.suppress(OSError):
                conn.send(("stop",))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while any(p.is_alive() for p in self._procs.values()) and loop.time() < deadline:
            await asyncio.sleep(0.05)
        for w, p in self._procs.items():
            if p.is_alive():
                self.log(f"sim: worker {w} did not stop; killed")
                p.kill()
            p.join(2)
            with contextlib.suppress(OSError, ValueError):
                loop.remove_reader(p.sentinel)
            conn = self._conns[w]
            with contextlib.suppress(EOFError, OSError):
                while conn.poll():
                    self._handle(conn.recv())
            with contextlib.suppress(OSError, ValueError):
                loop.remove_reader(conn.fileno())
            conn.close()
        if self._control is not None:
            self._control.close()
        if self.control is not None:
            self.control.close()
        for s in self.shards:
            if (st := self.stats.get(s.worker)) is not None:
                self.log(f"sim: worker {s.label}: {summary(st)}")


def behind_line(behind: dict[int, float], t: float) -> str:
    """The merged "running behind" line: the worst worker, each worker and the sum."""
    each = ", ".join(f"w{w} {b:.1f} s" for w, b in sorted(behind.items()))
    return (
        f"sim: running {max(behind.values()):.1f} s behind real time at t = {t:.1f} s "
        f"(worst worker; {each}; {sum(behind.values()):.1f} s over {len(behind)} workers; "
        "the host is too busy for this simulator)"
    )


def summary(st: dict[str, float]) -> str:
    late = 100 * st["overruns"] / max(st["ticks"], 1)
    return (
        f"{st['ticks']:.0f} steps, {late:.1f} % started late, {st['behind_s']:.1f} s behind "
        f"real time, {st['cpu_s']:.1f} s CPU"
    )


def merge_status(replies: list[dict[str, Any]]) -> dict[str, Any]:
    """Workers' status replies (in shard order) as one fleet's."""
    bad = [r for r in replies if not r.get("ok")]
    if bad:
        return bad[0]
    return {
        "ok": True, "t": min(r["t"] for r in replies),
        "ready": [x for r in replies for x in r["ready"]],
        "armed": [x for r in replies for x in r["armed"]],
        "mode": [x for r in replies for x in r["mode"]],
        "overruns": sum(r["overruns"] for r in replies),
        "ticks": sum(r["ticks"] for r in replies),
        "behind_s": max(r["behind_s"] for r in replies),
        "workers": [{k: r[k] for k in ("t", "overruns", "ticks", "behind_s")} for r in replies],
    }  # fmt: skip


class _Control(asyncio.DatagramProtocol):
    """The fleet's control port (the same JSON as :class:`sim_bridge.fleet.Fleet`'s)."""

    def __init__(self, fleet: ShardedFleet, guard: ControlGuard) -> None:
        self.fleet, self.guard = fleet, guard
        self.transport: asyncio.DatagramTransport | None = None
        self._tasks: set[asyncio.Task[None]] = set()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        task = asyncio.ensure_future(self._answer(data, addr))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _answer(self, data: bytes, addr: tuple[str, int]) -> None:
        req = self.guard.admit(data, addr)
        if isinstance(req, str):
            reply: dict[str, Any] = {"ok": False, "error": req}
        else:
            try:
                reply = await self.fleet.request(req)
            except Exception as exc:
                reply = {"ok": False, "error": str(exc)}
            if req.get("status") and reply.get("ok"):
                reply["control_refused"] = self.guard.refused
        if self.transport is not None:
            self.transport.sendto(json.dumps(reply).encode(), addr)
