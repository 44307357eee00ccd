"""Which host each child of a flight runs on: its command prefix ``ip netns exec NS``."""

from __future__ import annotations

from companion.wallclock import ENV as OFFSET_ENV
from swarm_tools.netbed.ip import in_netns
from swarm_tools.netbed.plan import Plan


class HostWrap:
    """``companion<i>`` on ``vehicle<i>``, ``sim`` on ``sim``, ``router`` (the only one) on
    ``router0``, ``router<k>`` on ``router<k>``;
    ``clock_offsets``: companion i's wall clock shifted by that many seconds."""

    def __init__(self, plan: Plan, clock_offsets: dict[int, float] | None = None) -> None:
        self.plan = plan
        self.offsets = dict(clock_offsets or {})

    def host_of(self, name: str) -> str:
        if name.startswith("companion"):
            return f"vehicle{name[len('companion') :]}"
        return {"router": "router0"}.get(name, name)

    def __call__(self, name: str) -> list[str]:
        prefix = in_netns(self.plan.host(self.host_of(name)).netns, [])
        vehicle = name[len("companion") :]
        if name.startswith("companion") and vehicle.isdigit() and int(vehicle) in self.offsets:
            prefix += ["env", f"{OFFSET_ENV}={self.offsets[int(vehicle)]:g}"]
        return prefix
