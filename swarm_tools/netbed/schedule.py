"""When the scenario's impairments happen during a flight: a partition into two halves some
seconds after the swarm enters transit, then the heal; or one router's host lost (its link
down for the rest of the flight: its clients must move to another router). Stepped by the
launcher's progress callback (once a second); the events are kept with their monotonic
times. A vehicle whose safety filter held it during the partition resumes by itself once
its data are fresh again (``safety.resume_after``); ``resume_after`` (default: never) has
the operator say ``start`` that many s after the heal as well (a vehicle in transit or
arrived ignores it)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from swarm_tools.fleet.progress import SwarmSummary
from swarm_tools.netbed import impair
from swarm_tools.netbed.plan import Plan


@dataclass(frozen=True)
class Scenario:
    """What the bed does to the network (and to one clock) during a flight."""

    loss: float = 0.0  # per direction, on every link between the swarm's hosts
    delay: float = 0.0  # s one way, on every Zenoh link between vehicles (relays)
    partition_after: float | None = None  # s after the first vehicle is in transit
    partition_for: float = 10.0  # s
    clock_offsets: dict[int, float] = field(default_factory=dict)  # vehicle -> s
    seed: int = 0
    resume_after: float | None = None  # s after the heal the operator says 'start' (None: not)
    router_lost_after: float | None = None  # s after the first vehicle is in transit
    router_lost: int = 1  # which router's host is lost (router 0 also serves the launcher)


def halves(plan: Plan, vehicles: int) -> tuple[list[str], list[str]]:
    """The vehicle hosts of the two halves (the first ``vehicles // 2`` and the rest)."""
    names = [f"vehicle{i}" for i in range(vehicles)]
    return names[: vehicles // 2], names[vehicles // 2 :]


class Timeline:
    """Applies the partition and the heal, or the router loss, at their times; ``events``:
    (what, monotonic t)."""

    def __init__(
        self, scenario: Scenario, plan: Plan, vehicles: int,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:  # fmt: skip
        self.scenario, self.plan, self.vehicles, self.clock = scenario, plan, vehicles, clock
        self.events: list[tuple[str, float]] = []
        self._transit_at: float | None = None
        self.send: Callable[[str], object] | None = None  # the operator's command sender

    def has(self, what: str) -> bool:
        return any(w == what for w, _ in self.events)

    def step(self, summary: SwarmSummary) -> None:
        sc, now = self.scenario, self.clock()
        if self._transit_at is None and summary.states.get("transit"):
            self._transit_at = now
            self.events.append(("transit", now))
        if self._transit_at is None:
            return
        lose = sc.router_lost_after
        if lose is not None and not self.has("router_lost") and now >= self._transit_at + lose:
            impair.host_down(self.plan.host(f"router{sc.router_lost}").netns)
            self.events.append(("router_lost", self.clock()))
        if sc.partition_after is None:
            return
        if not self.has("partition") and now >= self._transit_at + sc.partition_after:
            self.cut()
            self.events.append(("partition", self.clock()))
        elif self.has("partition") and not self.has("heal"):
            cut_at = dict(self.events)["partition"]
            if now >= cut_at + sc.partition_for:
                self.heal()
                self.events.append(("heal", self.clock()))
        elif self._resume_due(now) and self.send is not None:
            self.send("start")
            self.events.append(("resume", now))

    def _resume_due(self, now: float) -> bool:
        after = self.scenario.resume_after
        if after is None or not self.has("heal") or self.has("resume"):
            return False
        return now >= dict(self.events)["heal"] + after

    def cut(self) -> None:
        """Partition the vehicles into the two :func:`halves` (until :meth:`heal`)."""
        a, b = halves(self.plan, self.vehicles)
        for mine, theirs in ((a, b), (b, a)):
            far = [self.plan.host(h).address for h in theirs]
            for h in mine:
                impair.partition(self.plan.host(h).netns, far)

    def heal(self) -> None:
        for i in range(self.vehicles):
            impair.clear(self.plan.vehicle(i).netns, impair.PARTITION_PRIO)
