"""The sharding plan: which vehicles, and so which ports, each simulator worker hosts.

Pure: no processes, no sockets. Vehicle ``i`` keeps every number it has in one process
(system id ``i + 1``, ports ``+ i``, its home, its stream phase ``i / N``); a worker only
hosts a contiguous slice of the fleet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.config import Ports

AUTO_ABOVE = 150  # vehicles one process keeps in real time with few late steps
PER_WORKER = 122  # the most vehicles the automatic plan puts in one worker


@dataclass(frozen=True)
class Shard:
    """Worker ``worker`` hosts vehicles ``vehicles`` (global indices)."""

    worker: int
    vehicles: range

    @property
    def label(self) -> str:
        """``w1 v122-243``: how the worker's log lines are prefixed."""
        return f"w{self.worker} v{self.vehicles.start}-{self.vehicles.stop - 1}"

    def ports(self, ports: Ports) -> list[tuple[str, int]]:
        """Every (protocol, port) the worker binds for its vehicles."""
        out: list[tuple[str, int]] = []
        for i in self.vehicles:
            out.append(("udp", ports.api_local + i))
            if ports.gcs_local is not None:
                out.append(("udp", ports.gcs_local + i))
            if ports.tcp is not None:
                out.append(("tcp", ports.tcp + 10 * i))
        return out


def plan_shards(vehicles: int, workers: int) -> list[Shard]:
    """``vehicles`` split into ``workers`` contiguous slices differing by at most one
    (never more workers than vehicles)."""
    if vehicles < 1 or workers < 1:
        raise ValueError(f"vehicles and workers must be at least 1 ({vehicles}, {workers})")
    k = min(workers, vehicles)
    base, extra = divmod(vehicles, k)
    shards, start = [], 0
    for w in range(k):
        size = base + (1 if w < extra else 0)
        shards.append(Shard(w, range(start, start + size)))
        start += size
    return shards


def auto_workers(vehicles: int, cpus: int) -> int:
    """Workers when none are asked for: one up to :data:`AUTO_ABOVE` vehicles or on one
    CPU, else enough for :data:`PER_WORKER` each, at most one per CPU."""
    if vehicles <= AUTO_ABOVE or cpus < 2:
        return 1
    return max(1, min(cpus, math.ceil(vehicles / PER_WORKER)))


def owner(shards: list[Shard], vehicle: int) -> Shard:
    """The shard hosting global vehicle index ``vehicle``; ValueError if none does."""
    for s in shards:
        if vehicle in s.vehicles:
            return s
    raise ValueError(f"vehicle {vehicle} does not exist")
