"""The test bed's layout, pure: which namespaces exist and which address each host has.

Every host is a network namespace named ``<prefix>-<host>``, with one interface ``eth0``
joined by a veth pair to the bridge ``br0`` in the namespace ``<prefix>-br``. Addresses come
from the private test subnet 10.77.0.0/24: vehicles (``.1`` + i) and routers (``.121`` + r)
in 10.77.0.0/25, the simulator and the operator in the upper half, so a filter on the lower
half impairs the swarm's radio links and never the vehicle's wire to its autopilot.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

SUBNET = "10.77.0"
PREFIX_LEN = 24
SWARM_NET = f"{SUBNET}.0/25"  # the vehicles' hosts: what impairments apply to
DEFAULT_PREFIX = "swnb"
_PREFIX = re.compile(r"^[a-z][a-z0-9]{0,7}$")
_OTHERS = {"sim": 200, "operator": 201}
ROUTER_BASE = 121  # router r: .121 + r


@dataclass(frozen=True)
class Host:
    """One host: its name (``vehicle3``, ``sim``, ...), namespace and address."""

    name: str
    netns: str
    address: str
    port: str  # its veth end in the bridge namespace


@dataclass(frozen=True)
class Plan:
    prefix: str
    hosts: tuple[Host, ...]

    @property
    def bridge_netns(self) -> str:
        return f"{self.prefix}-br"

    def host(self, name: str) -> Host:
        for h in self.hosts:
            if h.name == name:
                return h
        raise KeyError(f"no host {name!r} in the test bed")

    def vehicle(self, i: int) -> Host:
        return self.host(f"vehicle{i}")

    def namespaces(self) -> list[str]:
        return [self.bridge_netns, *(h.netns for h in self.hosts)]


def address(name: str) -> str:
    """The address of host ``name`` (``vehicle<i>``, ``router<r>``, ``sim``, ``operator``)."""
    if name in _OTHERS:
        return f"{SUBNET}.{_OTHERS[name]}"
    for kind, base, limit in (("vehicle", 1, 120), ("router", ROUTER_BASE, 7)):
        if name.startswith(kind) and name[len(kind) :].isdigit():
            i = int(name[len(kind) :])
            if i < limit:
                return f"{SUBNET}.{base + i}"
    raise ValueError(f"no address for host {name!r}")


def make_plan(vehicles: int, routers: int = 0, prefix: str = DEFAULT_PREFIX) -> Plan:
    """``vehicles`` vehicle hosts, ``routers`` router hosts, a simulator and an operator."""
    if not _PREFIX.match(prefix):
        raise ValueError(f"prefix {prefix!r}: 1-8 lower-case letters and digits, a letter first")
    if not 1 <= vehicles <= 120 or not 0 <= routers <= 7:
        raise ValueError("1-120 vehicles and 0-7 routers")
    names = [f"vehicle{i}" for i in range(vehicles)] + [f"router{r}" for r in range(routers)]
    names += list(_OTHERS)
    hosts = tuple(Host(n, f"{prefix}-{n}", address(n), f"p{k}") for k, n in enumerate(names))
    return Plan(prefix, hosts)
