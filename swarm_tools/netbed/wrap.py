"""Which host each child of a flight runs on: its command prefix ``ip netns exec NS``."""

from __future__ import annotations

from companion.wallclock import ENV as OFFSET_ENV
from swarm_tools.netbed.ip import in_netns
from swarm_tools.netbed.plan import Plan

SIM_NICE = -10  # root only, as the bed is


class HostWrap:
    """``companion<i>`` on ``vehicle<i>``, ``sim`` on ``sim``, ``router`` on ``router0``;
    ``clock_offsets``: companion i's wall clock shifted by that many seconds.

    The simulator runs at nice ``SIM_NICE``: it stands in for one autopilot per vehicle,
    each on hardware of its own, and on a loaded shared machine one process for ten of them
    starved for 3 s and more (every companion lost its autopilot link at once)."""

    def __init__(self, plan: Plan, clock_offsets: dict[int, float] | None = None) -> None:
        self.plan = plan
        self.offsets = dict(clock_offsets or {})

    def host_of(self, name: str) -> str:
        if name.startswith("companion"):
            return f"vehicle{name[len('companion') :]}"
        return {"router": "router0"}.get(name, name)

    def __call__(self, name: str) -> list[str]:
        prefix = in_netns(self.plan.host(self.host_of(name)).netns, [])
        if name == "sim":
            prefix += ["nice", "-n", str(SIM_NICE)]
        vehicle = name[len("companion") :]
        if name.startswith("companion") and vehicle.isdigit() and int(vehicle) in self.offsets:
            prefix += ["env", f"{OFFSET_ENV}={self.offsets[int(vehicle)]:g}"]
        return prefix
