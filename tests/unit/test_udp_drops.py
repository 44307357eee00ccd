"""The kernel's per-socket UDP drop counters, read by port."""

from __future__ import annotations

import socket

from swarm_tools.bench.udp_drops import drops, parse

TEXT = """   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops
  10: 0100007F:3A98 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 11 2 0000000000000000 17
  11: 0100007F:3A99 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 12 2 0000000000000000 0
"""  # noqa: E501


def test_drops_are_read_per_local_port() -> None:
    assert parse(TEXT) == {15000: 17, 15001: 0}


def test_a_full_receive_buffer_counts_as_drops() -> None:
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
    ):
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        rx.bind(("127.0.0.1", 0))
        port = rx.getsockname()[1]
        before = drops([port])[port]
        for _ in range(200):
            tx.sendto(b"x" * 512, ("127.0.0.1", port))
        assert drops([port])[port] - before > 0
        assert drops([1])[1] == 0
