"""One flight on the test bed: build the hosts, impair the links, fly, always clean up.

The launcher itself (recorder, progress, operator commands) runs on the ``operator`` host;
every child is started on its own host by :class:`~swarm_tools.netbed.wrap.HostWrap`. The
fleet's :class:`~swarm_tools.fleet.flight.Flight` does the flying; the scenario's
:class:`~swarm_tools.netbed.schedule.Timeline` is stepped from its progress callback.
``netbed.json`` in the output folder holds the scenario, its events (s on the recording's
clock) and the packets each host's filters dropped.
"""

from __future__ import annotations

import json
import sys
import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path as FsPath
from typing import Any

from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.flight import Flight, FlightResult, keys_dir
from swarm_tools.fleet.processes import Processes
from swarm_tools.fleet.progress import SwarmSummary
from swarm_tools.fleet.recording import Recorder
from swarm_tools.fleet.watcher import SwarmWatcher
from swarm_tools.netbed import impair
from swarm_tools.netbed.bed import Bed
from swarm_tools.netbed.fleet import BedFleetConfig, on_bed
from swarm_tools.netbed.netns import entered
from swarm_tools.netbed.plan import DEFAULT_PREFIX, Plan, make_plan
from swarm_tools.netbed.schedule import Scenario, Timeline
from swarm_tools.netbed.wrap import HostWrap

Show = Callable[[SwarmSummary, float, float | None], None]


class BedFlight(Flight):
    """The fleet's flight, keeping its recorder (for the recording's clock) and giving the
    timeline the operator's command sender."""

    recorder: Recorder | None = None
    timeline: Timeline | None = None

    def _mission(
        self, watcher: SwarmWatcher, recorder: Recorder, stop: threading.Event
    ) -> FlightResult:
        self.recorder = recorder
        if self.timeline is not None:
            self.timeline.send = watcher.send
        return super()._mission(watcher, recorder, stop)


@dataclass
class BedResult:
    flight: FlightResult
    events: dict[str, float]  # s on the recording's clock
    dropped: dict[str, int]  # packets dropped by each host's filters


def _relays(cfg: BedFleetConfig, plan: Plan, out: FsPath, delay: float) -> Processes:
    relays = Processes(out / "logs", [sys.executable, "-P", "-m", "swarm_tools.netbed.relay"])
    for i in range(cfg.vehicles):
        host, port = plan.vehicle(i), cfg.listen_port(i)
        args = ["--listen", f"{host.address}:{port}", "--to", f"127.0.0.1:{port}"]
        relays.start(f"relay{i}", [*args, "--delay", f"{delay}"], HostWrap(plan)(f"companion{i}"))
    return relays


def _impair(plan: Plan, cfg: FleetRunConfig, sc: Scenario) -> None:
    for h in plan.hosts:
        impair.prepare(h.netns)
    if sc.loss > 0:
        swarm = [f"vehicle{i}" for i in range(cfg.vehicles)]
        swarm += [h.name for h in plan.hosts if h.name.startswith("router")]
        for k, name in enumerate(swarm):
            impair.set_loss(plan.host(name).netns, sc.loss, sc.seed + k)


def fly(
    cfg: FleetRunConfig, out: FsPath, sc: Scenario, stop: threading.Event,
    show: Show = lambda s, e, r: None, say: Callable[[str], None] = lambda line: None,
    prefix: str = DEFAULT_PREFIX,
) -> BedResult:  # fmt: skip
    """Fly ``cfg`` on a fresh bed with scenario ``sc``; the bed is gone when this returns."""
    if sc.delay > 0 and cfg.zenoh.topology != "peer":
        raise ValueError("delay (the relays) needs zenoh.topology peer")
    routers = 1 if cfg.zenoh.topology == "router" else 0
    plan = make_plan(cfg.vehicles, routers, prefix)
    out.mkdir(parents=True, exist_ok=True)
    bed_cfg = on_bed(cfg, plan, str((out / "keys").resolve()), relayed=sc.delay > 0)
    keys_dir(bed_cfg, out)  # the certificates name every host's address
    timeline = Timeline(sc, plan, cfg.vehicles)

    def on_progress(summary: SwarmSummary, elapsed: float, remaining: float | None) -> None:
        timeline.step(summary)
        show(summary, elapsed, remaining)

    relays: Processes | None = None
    flight = BedFlight(bed_cfg, out, on_progress, say, HostWrap(plan, sc.clock_offsets))
    flight.timeline = timeline
    with Bed(plan):
        try:
            _impair(plan, cfg, sc)
            if sc.delay > 0:
                relays = _relays(bed_cfg, plan, out, sc.delay)
            with entered(plan.host("operator").netns):
                result = flight.run(stop)
            dropped = {h.name: impair.dropped(h.netns) for h in plan.hosts}
        finally:
            if relays is not None:
                relays.stop(list(relays.children))
    t0 = flight.recorder.t0 if flight.recorder is not None else 0.0
    events = {what: round(t - t0, 3) for what, t in timeline.events}
    outcome = {"success": result.success, "reason": result.reason}
    record: dict[str, Any] = {
        "scenario": asdict(sc), "events": events, "dropped": dropped, "result": outcome
    }  # fmt: skip
    (out / "netbed.json").write_text(json.dumps(record, indent=2))
    return BedResult(result, events, dropped)
