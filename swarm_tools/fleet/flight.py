"""One flight: start everything, start the mission, watch it, stop everything.

Order: compile the law once (the companions then load it from the disk cache); start the
Zenoh routers (if asked; several are meshed), the simulator (unless the autopilots are
external) and one companion per vehicle (or, packed for a rehearsal, K per process:
:mod:`companion.packed`), all as fresh processes; only then open the launcher's own Zenoh
session (recorder and progress), so that nothing is ever forked from a process holding
one. Stop: companions first (each leaves its vehicle holding), then the simulator and the
routers.

Faults: before the mission starts, any child that ends stops the flight at once (its
name, exit status and last log lines are the reason). Once it has started, a companion
that ends is restarted by the :class:`Supervisor`'s policy, or given up on and reported;
the flight then ends when every vehicle it still has arrived. The simulator or the
only router ending is always fatal: every vehicle depends on them. Of several routers, one
ending is noted and the clients it had move to the others; the last one ending is fatal.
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
from swarm_tools.fleet.supervisor import Fault, Supervisor, describe_exit
from swarm_tools.fleet.watcher import REPEAT_S, SwarmWatcher
from swarm_tools.keys import ensure_keys

_END_STATES = {"arrived", "landed"}
_NOT_READY = {"connect", "wait_ready", ""}
_START_UP = {"ready", "starting"}


@dataclass
class FlightResult:
    success: bool
    reason: str
    interrupted: bool = False
    exit_codes: dict[str, int] = field(default_factory=dict)
    elapsed_s: float = math.nan
    faults: list[Fault] = field(default_factory=list)
    lost: list[int] = field(default_factory=list)  # vehicles given up on


def mission_end(
    n: int, statuses: dict[int, dict[str, object]], gave_up: set[int], took: float
) -> FlightResult:
    """The flight's result once every vehicle kept is arrived or landed: a success only if
    each of the ``n`` reached the end of the path (its law's phase ``ARRIVED``, 2; a vehicle
    the safety filter landed on the way is ``landed`` too, but short of it) and none was
    given up on."""
    kept = [v for v in range(n) if v not in gave_up]
    short = [v for v in kept if not _phase_at_least(statuses.get(v, {}).get("phase"), 2)]
    if not short and len(kept) == n:
        return FlightResult(True, f"all {n} vehicles arrived in {took:.1f} s")
    parts = [f"{len(kept) - len(short)} of {n} vehicles arrived in {took:.1f} s"]
    if short:
        parts.append("landed short of the path's end: " + ", ".join(f"vehicle {v}" for v in short))
    if gave_up:
        parts.append("lost " + ", ".join(f"companion{v}" for v in sorted(gave_up)))
    return FlightResult(False, "; ".join(parts))


def _phase_at_least(phase: object, wanted: int) -> bool:
    return isinstance(phase, int | float) and phase >= wanted


def _dump(path: FsPath, data: object) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def sim_behind(log: FsPath) -> str | None:
    """The simulator's last word on running behind real time, if it said any."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return None
    said = [line for line in lines if "behind real time" in line]
    return said[-1].removeprefix("sim: ").strip() if said else None


def ended_early(procs: Processes, name: str, code: int, when: str) -> str:
    """``name`` ended ``when``: its exit status and the last lines of its log."""
    tail = "".join(f"\n    {line}" for line in procs.tail(name))
    return f"{name} ended {when} ({describe_exit(code)}); {procs.log(name)} ends:{tail or ' -'}"


def _wait_for_port(procs: Processes, name: str, endpoint: str, timeout: float) -> bool:
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        code = procs.children[name].poll()
        if code is not None:
            raise RuntimeError(ended_early(procs, name, code, "during start-up"))
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex((host, int(port))) == 0:
                return True
        time.sleep(0.1)
    return False


def keys_dir(cfg: FleetRunConfig, out: FsPath) -> str:
    """The flight's keys: made (or completed) before anything starts, in tls mode."""
    keys = cfg.keys_dir()
    if cfg.zenoh.security == "tls" or cfg.mavlink_signing:
        ensure_keys(keys, cfg.companion.swarm, list(range(cfg.vehicles)), ["operator"],
                    cfg.zenoh.router_ids(), cfg.zenoh.all_hosts())  # fmt: skip
    return str(keys.resolve())


Wrap = Callable[[str], list[str]]  # child name -> its command prefix (its host's namespace)


def _no_wrap(name: str) -> list[str]:
    return []


# How often a router turns Zenoh's 10 s SO_LINGER off on its new links (swarm_common.tcp_linger):
# a link to a lost host then closes at once, not blocking one of the router's RX threads 10 s
# (the ~11 s split of issue 12 (c); docs/reliability.md).
ROUTER_LINGER_GUARD_MS = 200


def router_args(cfg: FleetRunConfig, router: int, keys: str) -> list[str]:
    """``swarm router`` arguments of router ``router``: it listens on its endpoint and
    dials every other router (a full mesh; Zenoh keeps one link per pair); its lease is the
    companions' (a lost router is noticed as fast as a lost neighbour), and so is its dial
    timeout (a lost router is re-dialled within a lease); its links never linger on close."""
    z = cfg.zenoh
    flags = ["--insecure"] if z.security == "plain" else ["--keys", keys]
    flags += ["--vehicles", str(cfg.vehicles), "--swarm", cfg.companion.swarm]
    flags += ["--router-id", str(router), "--routers", str(z.routers)]
    flags += ["--lease-ms", str(cfg.companion.zenoh.lease_ms)]  # as the companions' own
    flags += ["--open-timeout-ms", str(cfg.dial_timeout_ms())]  # a lost router: re-dial short
    flags += ["--linger-guard-ms", str(ROUTER_LINGER_GUARD_MS)]  # its links close at once
    others = [a for k in z.router_ids() if k != router for a in ("--connect", z.router_endpoint(k))]
    return ["router", "--listen", z.router_endpoint(router), *others, *flags]


def _start_routers(cfg: FleetRunConfig, procs: Processes, keys: str, wrap: Wrap) -> None:
    z = cfg.zenoh
    for k in z.router_ids():
        procs.start(z.router_name(k), router_args(cfg, k, keys), wrap(z.router_name(k)))
    for k in z.router_ids():
        if not _wait_for_port(procs, z.router_name(k), z.router_endpoint(k), 15.0):
            raise RuntimeError(f"the Zenoh router did not listen on {z.router_endpoint(k)}")


# Companions run this much lower in priority than the simulator when the launcher starts
# one: the simulator stands in for autopilots on hardware of their own, which no companion
# can starve. Starved, it fell behind real time by a second in an unimpaired 10-vehicle
# flight on a 2-core host, and the ring lost its shape as the vehicles lagged their commands.
# 10, not 5 (2026-12-17, 25 processes on 2 cores, once each scheduling group got its nice):
# at 5 the simulator still waited on the run queue 70 % of the time and ran at 0.9 of real
# time, so every companion's own telemetry went late and the safety filter held them all;
# at 10 it kept real time (the companions, short of CPU, overran instead: an honest figure).
COMPANION_NICE = 10


def _start_children(
    cfg: FleetRunConfig, out: FsPath, procs: Processes, keys: str, wrap: Wrap = _no_wrap
) -> None:
    configs = out / "configs"
    _start_routers(cfg, procs, keys, wrap)
    if not cfg.external:  # external autopilots are someone else's to start
        sim_file = _dump(configs / "sim.yaml", cfg.sim_config(keys).model_dump(mode="json"))
        procs.start("sim", ["sim", "--config", sim_file], wrap("sim"))
    for i in range(cfg.vehicles):
        tick_log = str(out / "logs" / f"ticks{i}.jsonl")
        (out / "tlogs").mkdir(parents=True, exist_ok=True)
        tlog = str((out / "tlogs" / f"vehicle{i}.tlog").resolve())
        state = str((out / "state" / f"vehicle{i}").resolve())  # the run's, not the user's
        data = cfg.companion_config(i, tick_log, keys, tlog, state).model_dump(mode="json")
        _dump(configs / f"companion{i}.yaml", data)
    pattern = str(configs / "companion{id}.yaml")
    nice = 0 if cfg.external else COMPANION_NICE
    for name, vehicles in cfg.companion_hosts().items():
        ids = [a for v in vehicles for a in ("--vehicle-id", str(v))]
        if cfg.packed:
            args = ["packed", "--config", pattern, *ids]
        else:
            args = [
                "companion",
                "--config",
                pattern.replace("{id}", name.removeprefix("companion")),
                *ids,
            ]
        procs.start(name, args, wrap(name), nice=nice)


class Flight:
    """The launcher's view of one flight, stepped at the recording rate."""

    def __init__(
        self,
        cfg: FleetRunConfig,
        out: FsPath,
        show: Callable[[SwarmSummary, float, float | None], None],
        say: Callable[[str], None] = lambda line: None,
        wrap: Wrap = _no_wrap,
    ) -> None:
        """``wrap``: each child's command prefix (the test bed starts each in its host)."""
        self.wrap = wrap
        self.cfg = cfg
        self.out = out
        self.show = show
        self.say = say
        self.path = cfg.companion.mission.path.build()
        self.procs = Processes(out / "logs")
        self.supervisor = Supervisor(cfg.restart)
        self.faults: list[Fault] = []
        self.routers_lost: set[str] = set()  # of several routers, those that ended in flight

    def run(self, stop: threading.Event) -> FlightResult:
        cfg = self.cfg
        compile_law(cfg.companion.law, 1.0 / cfg.companion.rate_hz)
        started = time.monotonic()
        watcher: SwarmWatcher | None = None
        recorder: Recorder | None = None
        result = FlightResult(False, "not started")
        try:
            keys = keys_dir(cfg, self.out)
            _start_children(cfg, self.out, self.procs, keys, self.wrap)
            mode: Literal["peer", "client"] = "client" if cfg.zenoh.topology == "router" else "peer"
            watcher = SwarmWatcher(
                cfg.companion.swarm, cfg.observer_endpoints(), mode, cfg.security(keys)
            )
            meta = meta_for(
                cfg.companion.swarm, cfg.vehicles, cfg.companion.law, cfg.companion.mission,
                cfg.thresholds, cfg.record_rate,
            )  # fmt: skip
            recorder = Recorder(watcher, self.out / "recording", meta)
            result = self._mission(watcher, recorder, stop)
        except RuntimeError as err:  # a child that could not start
            result = FlightResult(False, str(err))
        except Exception as err:  # a launcher failure still stops every child below
            result = FlightResult(False, f"launcher error: {err!r}")
        finally:
            result.faults, result.lost = list(self.faults), sorted(self.supervisor.gave_up)
            self.wind_down(result, recorder, watcher)
            result.elapsed_s = time.monotonic() - started
            if (behind := sim_behind(self.procs.log("sim"))) is not None:
                self.say(f"fleet: warning: the simulator was {behind}; its vehicles flew slowly")
        return result

    def wind_down(
        self, result: FlightResult, recorder: Recorder | None, watcher: SwarmWatcher | None
    ) -> None:
        """Stop the companions, close the recording and the watcher, then stop the simulator
        and the routers. Each step runs whatever an earlier one raised (said, not raised): a
        failing close never leaves the simulator running nor the launcher waiting on a
        session."""
        attempt, procs, cfg = self._attempt, self.procs, self.cfg
        if recorder is not None:
            outcome = {"success": result.success, "reason": result.reason,
                       "interrupted": result.interrupted}  # fmt: skip
            attempt("marking the recording's end", lambda: recorder.mark_end(outcome))
        companions = list(cfg.companion_hosts())
        attempt("stopping the companions",
                lambda: result.exit_codes.update(procs.stop(companions, timeout=15.0)))  # fmt: skip
        if recorder is not None:
            attempt("sampling the last statuses", recorder.sample)
            attempt("closing the recording", recorder.close)
        if watcher is not None:
            attempt("closing the watcher", watcher.close)
        others = ["sim", *cfg.zenoh.router_names()]
        attempt("stopping the simulator and routers",
                lambda: result.exit_codes.update(procs.stop(others)))  # fmt: skip
        attempt("killing what is left", procs.kill_all)

    def _attempt(self, what: str, step: Callable[[], object]) -> None:
        try:
            step()
        except Exception as err:
            self.say(f"fleet: warning: {what} failed: {err!r}")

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
            fatal = self.check_children(phase, now, recorder)
            if fatal is not None:
                return FlightResult(False, fatal)
            statuses = {v: st for v, st in watcher.status.items() if v in watcher.alive}
            states = [str(statuses.get(v, {}).get("state", "")) for v in range(n)]
            kept = [v for v in range(n) if v not in self.supervisor.gave_up]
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
                elif start_sent and now - said_at >= REPEAT_S:
                    watcher.repeat(start_sent, sorted(watcher.alive - acked))
                    said_at = now
            elif phase == "flying":
                if not kept:
                    return FlightResult(False, f"every one of the {n} vehicles was given up on")
                if all(states[v] in _END_STATES for v in kept):
                    phase, arrived_at = "linger", now
                elif now > phase_deadline:
                    return FlightResult(False, f"time limit {cfg.time_limit:g} s: {states}")
                elif start_sent and "ready" in states and now - said_at > 3.0:
                    # Acknowledged means received: a vehicle whose link dropped just then
                    # is ready again without having started. Say it again, as an operator would.
                    start_sent, said_at = watcher.send("start"), now
            elif phase == "linger" and now - arrived_at >= cfg.linger:
                took = arrived_at - started_at  # the last statuses heard, alive or not
                return mission_end(n, watcher.status, self.supervisor.gave_up, took)
        return FlightResult(False, "interrupted", interrupted=True)

    def check_children(self, phase: str, now: float, recorder: Recorder | None) -> str | None:
        """Handle children that ended: the reason to stop the flight, or None to go on."""
        for name, code in sorted(self.procs.exited().items()):
            vehicle = int(name[9:]) if name.startswith("companion") else None
            if phase in _START_UP:
                return ended_early(self.procs, name, code, "during start-up")
            if name.startswith("pack"):
                return ended_early(self.procs, name, code, "in flight; a pack is never restarted")
            if name in self.cfg.zenoh.router_names() and self._router_lost(name, code, now):
                continue
            if vehicle is None:
                return ended_early(self.procs, name, code, "in flight; every vehicle needs it")
            if not self.supervisor.handled(vehicle):
                self._note(self.supervisor.ended(vehicle, code, now), recorder)
        for vehicle in self.supervisor.due(now):
            self.procs.restart(f"companion{vehicle}")
            self._note([self.supervisor.restarted(vehicle, now)], recorder)
        return None

    def _router_lost(self, name: str, code: int, now: float) -> bool:
        """One of several routers ended in flight: noted, and the flight goes on through the
        others while any is left (True); the last one (or the only one) is fatal (False)."""
        if name in self.routers_lost:
            return True
        gone = {name, *self.routers_lost}
        left = [r for r in self.cfg.zenoh.router_names() if r not in gone]
        if not left:
            return False
        self.routers_lost.add(name)
        self.say(f"fleet: {name} ended in flight ({describe_exit(code)}); "
                 f"the swarm goes on through {', '.join(left)}")  # fmt: skip
        return True

    def _note(self, faults: list[Fault], recorder: Recorder | None) -> None:
        for f in faults:
            self.faults.append(f)
            if recorder is not None:
                recorder.fault(f.t, f.vehicle, f.kind, f.detail)
            self.say(f"fleet: {f.line()}")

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
