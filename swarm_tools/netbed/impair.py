"""Impairing the swarm's links with what this kernel has: ``tc`` u32 filters and ``mirred``.

This kernel has neither the netem qdisc nor the gact action (nor nftables or iptables), so
``tc filter ... action drop`` and ``gact random`` do not exist. What does exist: the
``clsact`` qdisc, the ``u32`` classifier and the ``mirred`` action. A packet is dropped by
redirecting it to the host's ``sink0``, a veth end that is down (the kernel drops
what is sent to a device that is down; the ``clsact`` qdisc counts it).

* **Partition**: on each host's ``eth0`` egress, a u32 filter per unreachable destination.
* **Random loss** ``p``: u32 has no random source, so the filter keys on the low byte of the
  IPv4 identification field, which Linux increments per packet on every connected socket (TCP:
  Zenoh's links; a connected UDP socket: the probe) and which a retransmission does not
  repeat. ``round(256 p)`` of the values 1-255, picked at random (seeded), are dropped:
  exact loss ``k/256`` per 256 packets of a flow in a random pattern. Never 0: packets
  sent without a connected socket carry identification 0 (a SYN-ACK, a reset), so a drop
  set holding 0 would drop every retransmission of a handshake (handshakes are not
  impaired). Only traffic to the swarm's hosts (:data:`~swarm_tools.netbed.plan.SWARM_NET`)
  is impaired: not the vehicle's wire to its autopilot, not the operator. ``incoming``:
  the same on the host's ``eth0`` ingress for what it receives from the swarm's hosts (one
  host's loss in both directions, as the soak's loss burst needs).
"""

from __future__ import annotations

import random
import re

from swarm_tools.netbed.ip import in_netns, run, tc_batch
from swarm_tools.netbed.plan import SWARM_NET

PARTITION_PRIO = 1
LOSS_PRIO = 2
_REDIRECT = "action mirred egress redirect dev sink0"


def loss_values(p: float, seed: int = 0) -> list[int]:
    """The identification low bytes dropped for loss ``p`` (0 ≤ p ≤ 1): round(256 p) of them."""
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"loss {p} is not a probability")
    return sorted(random.Random(seed).sample(range(1, 256), min(255, round(256 * p))))


def loss_lines(p: float, seed: int = 0, incoming: bool = False) -> list[str]:
    """The ``tc -batch`` lines that drop ``p`` of what a host sends to the swarm's hosts
    (``incoming``: of what it receives from them)."""
    hook, match = ("ingress", "src") if incoming else ("egress", "dst")
    return [
        f"filter add dev eth0 {hook} protocol ip prio {LOSS_PRIO} u32 match ip {match} "
        f"{SWARM_NET} match u8 {v:#04x} 0xff at 5 {_REDIRECT}"
        for v in loss_values(p, seed)
    ]


def partition_lines(unreachable: list[str]) -> list[str]:
    """The ``tc -batch`` lines that drop everything a host sends to ``unreachable``."""
    return [
        f"filter add dev eth0 egress protocol ip prio {PARTITION_PRIO} u32 "
        f"match ip dst {addr}/32 {_REDIRECT}"
        for addr in unreachable
    ]


def prepare(netns: str) -> None:
    """The ``clsact`` qdisc the filters hang on (once per host)."""
    run(in_netns(netns, ["tc", "qdisc", "replace", "dev", "eth0", "clsact"]))


def set_loss(netns: str, p: float, seed: int = 0, incoming: bool = False) -> None:
    """Loss ``p`` on what the host sends (and, ``incoming``, receives) to the swarm's hosts."""
    clear(netns, LOSS_PRIO)
    lines = loss_lines(p, seed)
    if incoming:
        lines += loss_lines(p, seed + 1, incoming=True)
    tc_batch(netns, lines)


def partition(netns: str, unreachable: list[str]) -> None:
    clear(netns, PARTITION_PRIO)
    tc_batch(netns, partition_lines(unreachable))


def clear(netns: str, prio: int) -> None:
    """Remove the filters of priority ``prio``, both ways (none there: nothing happens)."""
    for hook in ("egress", "ingress"):
        cmd = ["tc", "filter", "del", "dev", "eth0", hook, "protocol", "ip", "prio", str(prio)]
        run(in_netns(netns, cmd), check=False)


def dropped(netns: str) -> int:
    """Packets this host's filters dropped so far (the clsact qdisc's drop counter)."""
    out = run(in_netns(netns, ["tc", "-s", "qdisc", "show", "dev", "eth0"]), check=False)
    found = re.search(r"qdisc clsact .*?\(dropped (\d+)", out, re.S)
    return int(found.group(1)) if found else 0


def host_down(netns: str) -> None:
    """The host is lost: its only link to the others goes down (its processes live on,
    unreachable, as on a host whose radio died); the bed's removal takes it away."""
    run(in_netns(netns, ["ip", "link", "set", "eth0", "down"]))
