"""One flight on the test bed: build the hosts, impair the links, fly, always clean up.

The launcher itself (recorder, progress, operator commands, the scenario's timeline) is a
process of its own on the ``operator`` host (:mod:`swarm_tools.netbed.launch`); this
process never changes namespace. Every child is started on its own host by
:class:`~swarm_tools.netbed.wrap.HostWrap`.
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
from swarm_tools.fleet.flight import FlightResult, keys_dir
from swarm_tools.fleet.processes import Processes
from swarm_tools.netbed import impair
from swarm_tools.netbed.bed import Bed
from swarm_tools.netbed.fleet import BedFleetConfig, on_bed
from swarm_tools.netbed.launch import Show, launch
from swarm_tools.netbed.plan import DEFAULT_PREFIX, Plan, make_plan
from swarm_tools.netbed.schedule import Scenario


@dataclass
class BedResult:
    flight: FlightResult
    events: dict[str, float]  # s on the recording's clock
    dropped: dict[str, int]  # packets dropped by each host's filters


def _relays(cfg: BedFleetConfig, plan: Plan, out: FsPath, delay: float) -> Processes:
    """One relay process (:mod:`swarm_tools.netbed.hub`) for every vehicle's Zenoh link: it
    listens on vehicle i's address in its namespace, in front of its listener on loopback."""
    relays = Processes(out / "logs", [sys.executable, "-P", "-m", "swarm_tools.netbed.hub"])
    links: list[str] = []
    for i in range(cfg.vehicles):
        host, port = plan.vehicle(i), cfg.listen_port(i)
        links += ["--link", host.netns, f"{host.address}:{port}", f"127.0.0.1:{port}"]
    relays.start("relays", [*links, "--delay", f"{delay}"])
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
    routers = len(cfg.zenoh.router_ids())
    if sc.router_lost_after is not None and not 0 <= sc.router_lost < routers:
        raise ValueError(f"router {sc.router_lost} to lose: the fleet has {routers} routers")
    plan = make_plan(cfg.vehicles, routers, prefix)
    out.mkdir(parents=True, exist_ok=True)
    bed_cfg = on_bed(cfg, plan, str((out / "keys").resolve()), relayed=sc.delay > 0)
    keys_dir(bed_cfg, out)  # the certificates name every host's address
    relays: Processes | None = None
    with Bed(plan):
        try:
            _impair(plan, cfg, sc)
            if sc.delay > 0:
                relays = _relays(bed_cfg, plan, out, sc.delay)
            job = {"fleet": bed_cfg.model_dump(mode="json"), "scenario": asdict(sc),
                   "prefix": prefix, "routers": routers, "out": str(out.resolve())}  # fmt: skip
            result, events = launch(plan, job, stop, show, say)
            dropped = {h.name: impair.dropped(h.netns) for h in plan.hosts}
        finally:
            if relays is not None:
                relays.stop(list(relays.children))
    outcome = {"success": result.success, "reason": result.reason}
    record: dict[str, Any] = {
        "scenario": asdict(sc), "events": events, "dropped": dropped, "result": outcome
    }  # fmt: skip
    (out / "netbed.json").write_text(json.dumps(record, indent=2))
    return BedResult(result, events, dropped)
