"""A fleet file put on the test bed: each companion on its vehicle's host, the simulator on
its own, Zenoh endpoints on the hosts' addresses (TLS on, as the fleet file says).

:class:`BedFleetConfig` is the fleet's own :class:`FleetRunConfig` with one setting more:
``relayed``, where each companion listens on its host's loopback behind a delaying relay
(:mod:`swarm_tools.netbed.hub`, one process for all) that listens on the host's address for it.
"""

from __future__ import annotations

from companion.config import CompanionConfig
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.netbed.plan import Plan


class BedFleetConfig(FleetRunConfig):
    relayed: bool = False

    def companion_config(
        self,
        vehicle: int,
        tick_log: str | None,
        keys: str = "keys",
        tlog: str | None = None,
        state_dir: str | None = None,
    ) -> CompanionConfig:
        cfg = super().companion_config(vehicle, tick_log, keys, tlog, state_dir)
        if not self.relayed or self.zenoh.topology != "peer":
            return cfg
        data = cfg.model_dump()
        data["zenoh"]["listen"] = [f"tcp/127.0.0.1:{self.listen_port(vehicle)}"]
        return CompanionConfig.model_validate(data)

    def listen_port(self, vehicle: int) -> int:
        return self.zenoh.base_port + 1 + vehicle


def on_bed(cfg: FleetRunConfig, plan: Plan, keys: str, relayed: bool = False) -> BedFleetConfig:
    """``cfg`` with the bed's addresses: the simulator binds its host's address and sends
    vehicle i's API link to vehicle i's host; peer i listens on its host (``relayed``:
    behind its relay); router k runs on host ``router<k>``. No GCS link (no GCS host)."""
    data = cfg.model_dump(mode="json")
    addrs = [plan.vehicle(i).address for i in range(cfg.vehicles)]
    sim = data["sim"]
    sim["ports"] = {**sim["ports"], "bind": plan.host("sim").address, "hosts": addrs,
                    "gcs_local": None}  # fmt: skip
    zen = data["zenoh"]
    if zen["topology"] == "router":  # router k on host router<k>
        zen["host"] = plan.host("router0").address
        zen["router_hosts"] = [plan.host(f"router{k}").address for k in range(zen["routers"])]
    else:
        zen["hosts"] = addrs
    zen["keys"] = keys
    return BedFleetConfig.model_validate({**data, "relayed": relayed})
