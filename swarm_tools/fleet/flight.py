"""One simulated flight: start everything, start the mission, watch it, stop everything.

Order: compile the law once (the companions then load it from the disk cache); start the
Zenoh router (if asked), the simulator and one companion per vehicle, all as fresh
processes; only then open the launcher's own Zenoh session (recorder and progress), so
that nothing is ever forked from a process holding one. Stop: companions first (each
leaves its vehicle holding), then the simulator and the router.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Literal

import yaml

from companion.law.distributed import compile_law
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.processes import Processes
from swarm_tools.fleet.progress import SwarmSummary, summarise
from swarm_tools.fleet.recording import Recorder, meta_for
from swarm_tools.fleet.watcher import SwarmWatcher

_END_STATES = {"arrived", "landed"}
_NOT_READY = {"connect", "wait_ready", ""}


@dataclass
class FlightResult:
    success: bool
    reason: str
    interrupted: bool = False
    exit_codes: dict[str, int] = field(default_factory=dict)
    elapsed_s: float = math.nan


def _dump(path: FsPath, data: object) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def _wait_for_port(endpoint: str, timeout: float) -> bool:
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex((host, int(port))) == 0:
                return True
        time.sleep(0.1)
    return False


def _start_children(cfg: FleetRunConfig, out: FsPath, procs: Processes) -> None:
    configs = out / "configs"
    if cfg.zenoh.topology == "router":
        procs.start("router", ["router", "--listen", cfg.zenoh.router_endpoint()])
        if not _wait_for_port(cfg.zenoh.router_endpoint(), 15.0):
            raise RuntimeError(f"the Zenoh router did not listen on {cfg.zenoh.router_endpoint()}")
    sim_file = _dump(configs / "sim.yaml", cfg.sim_config().model_dump(mode="json"))
    procs.start("sim", ["sim", "--config", sim_file])
    for i in range(cfg.vehicles):
        tick_log = str(out / "logs" / f"ticks{i}.jsonl")
        data = cfg.companion_config(i, tick_log).model_dump(mode="json")
        path = _dump(configs / f"companion{i}.yaml", data)
        procs.start(f"companion{i}", ["companion", "--config", path, "--vehicle-id", str(i)])


class Flight:
    """The launcher's view of one flight, stepped at the recording rate."""

    def __init__(
        self,
        cfg: FleetRunConfig,
        out: FsPath,
        show: Callable[[SwarmSummary, float, float | None], None],
    ) -> None:
        self.cfg = cfg
        self.out = out
        self.show = show
        self.path = cfg.companion.mission.path.build()
        self.procs = Processes(out / "logs")

    def run(self, stop: threading.Event) -> FlightResult:
        cfg = self.cfg
        compile_law(cfg.companion.law, 1.0 / cfg.companion.rate_hz)
        started = time.monotonic()
        watcher: SwarmWatcher | None = None
        recorder: Recorder | None = None
        result = FlightResult(False, "not started")
        try:
            _start_children(cfg, self.out, self.procs)
            mode: Literal["peer", "client"] = "client" if cfg.zenoh.topology == "router" else "peer"
            watcher = SwarmWatcher(cfg.companion.swarm, cfg.observer_endpoints(), mode)
            meta = meta_for(
                cfg.companion.swarm, cfg.vehicles, cfg.companion.law, cfg.companion.mission,
                cfg.thresholds, cfg.record_rate,
            )  # fmt: skip
            recorder = Recorder(watcher, self.out / "recording", meta)
            result = self._mission(watcher, recorder, stop)
        except Exception as err:  # a launcher failure still stops every child below
            result = FlightResult(False, f"launcher error: {err!r}")
        finally:
            if recorder is not None:
                recorder.mark_end()
            companions = [f"companion{i}" for i in range(cfg.vehicles)]
            result.exit_codes.update(self.procs.stop(companions, timeout=15.0))
            if recorder is not None:
                recorder.sample()
                recorder.close()
            if watcher is not None:
                watcher.close()
            result.exit_codes.update(self.procs.stop(["sim", "router"]))
            self.procs.kill_all()
            result.elapsed_s = time.monotonic() - started
        return result

    def _mission(
        self, watcher: SwarmWatcher, recorder: Recorder, stop: threading.Event
    ) -> FlightResult:
        cfg, n = self.cfg, self.cfg.vehicles
        period = 1.0 / cfg.record_rate
        phase, phase_deadline = "ready", time.monotonic() + cfg.ready_timeout
        start_sent: str | None = None
        started_at = arrived_at = said_at = math.nan
        next_show = 0.0
        while not stop.wait(period):
            recorder.sample()
            now = time.monotonic()
            died = self.procs.exited()
            if died:
                return FlightResult(False, f"process ended early: {died}")
            statuses = {v: st for v, st in watcher.status.items() if v in watcher.alive}
            states = [str(statuses.get(v, {}).get("state", "")) for v in range(n)]
            if now >= next_show:
                next_show = now + 1.0
                self._show(watcher, now, started_at)
            if phase == "ready":
                ready = all(s not in _NOT_READY for s in states)
                if ready and cfg.start == "operator":
                    start_sent, said_at = watcher.send("start"), now
                    phase, phase_deadline = "starting", now + 5.0
                elif ready:
                    phase, started_at = "flying", now
                    phase_deadline = now + cfg.time_limit
                elif now > phase_deadline:
                    return FlightResult(False, f"not every vehicle became ready: {states}")
            elif phase == "starting":
                acked = watcher.acknowledged(start_sent or "")
                if len(acked) == n:
                    phase, started_at, phase_deadline = "flying", now, now + cfg.time_limit
                elif now > phase_deadline:
                    return FlightResult(False, f"'start' acknowledged by {sorted(acked)} only")
            elif phase == "flying":
                if all(s in _END_STATES for s in states):
                    phase, arrived_at = "linger", now
                elif now > phase_deadline:
                    return FlightResult(False, f"time limit {cfg.time_limit:g} s: {states}")
                elif start_sent and "ready" in states and now - said_at > 3.0:
                    # Acknowledged means received: a vehicle whose link dropped just then
                    # is ready again without having started. Say it again, as an operator would.
                    start_sent, said_at = watcher.send("start"), now
            elif phase == "linger" and now - arrived_at >= cfg.linger:
                return FlightResult(
                    True, f"all {n} vehicles arrived in {arrived_at - started_at:.1f} s"
                )
        return FlightResult(False, "interrupted", interrupted=True)

    def _show(self, watcher: SwarmWatcher, now: float, started_at: float) -> None:
        summary = summarise(
            watcher.latest, watcher.status, watcher.alive, self.path,
            self.cfg.companion.law.radius, now,
        )  # fmt: skip
        remaining = None
        if summary.states.get("transit") or summary.states.get("arrived"):
            left = max(0.0, self.path.length - summary.progress_m)
            remaining = left / self.cfg.companion.mission.transit_speed
        elapsed = now - started_at if math.isfinite(started_at) else 0.0
        self.show(summary, elapsed, remaining)
