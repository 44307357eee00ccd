"""Ports for integration tests: each test its own block, none handed out twice in one run.

Blocks lie below the kernel's ephemeral range (32768-60999 on Linux): no outgoing connection
of any process can hold one of them by chance, as one did when two tests shared a base and a
connection of the first still held the second's router port. A block with any port busy now
(UDP or TCP) is skipped. The layout inside a block is fixed, so a test names what a port is
for (``ports.api_remote + i``), never a number.
"""

from __future__ import annotations

import itertools
import socket
from dataclasses import dataclass

from tests.integration.processes import port_free

FIRST, LAST = 15000, 32600  # 88 blocks; tests/integration/test_netbed.py uses 12000-12999
BLOCK = 200
MAX_VEHICLES = 25


@dataclass(frozen=True)
class PortBlock:
    """``BLOCK`` consecutive ports from ``base``; each use has its own range of them."""

    base: int

    @property
    def api_local(self) -> int:
        """The simulator's API port of vehicle 0 (vehicle i: +i)."""
        return self.base

    @property
    def api_remote(self) -> int:
        """Where vehicle 0's API link sends to: its companion or a test client (+i)."""
        return self.base + MAX_VEHICLES

    @property
    def gcs_remote(self) -> int:
        """Where the simulator's GCS link sends to (one port for every vehicle)."""
        return self.base + 2 * MAX_VEHICLES

    @property
    def gcs_local(self) -> int:
        """The simulator's GCS port of vehicle 0 (+i)."""
        return self.base + 3 * MAX_VEHICLES

    @property
    def tcp(self) -> int:
        """The simulator's TCP port of vehicle 0 (+10·i, as SITL's 5760 + 10·i): 5 vehicles."""
        return self.base + 100

    @property
    def control(self) -> int:
        """The simulator's fault-control port."""
        return self.base + 150

    @property
    def zenoh(self) -> int:
        """Zenoh: the router or companion 0's listener (companion i: +i, or +1+i behind a
        router); 30 ports."""
        return self.base + 160

    def spare(self, k: int) -> int:
        """Spare port ``k`` (0-9) for anything else a test serves (a web page, a replay)."""
        if not 0 <= k < 10:
            raise ValueError(f"spare port {k}: 0-9 only")
        return self.base + 190 + k


_bases = itertools.cycle(range(FIRST, LAST - BLOCK + 1, BLOCK))


def take() -> PortBlock:
    """The next block whose every port is free now (the blocks cycle when all were used)."""
    for _ in range((LAST - FIRST) // BLOCK):
        block = PortBlock(next(_bases))
        if all(
            port_free(kind, block.base + k)
            for k in range(BLOCK)
            for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM)
        ):
            return block
    raise RuntimeError(f"no free block of {BLOCK} ports in {FIRST}-{LAST} on 127.0.0.1")
