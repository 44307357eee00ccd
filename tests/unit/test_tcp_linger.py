"""Zenoh's 10 s SO_LINGER is turned off on a process's TCP sockets, nothing else touched."""

from __future__ import annotations

import os
import socket
import struct
import time
from collections.abc import Iterator

import pytest

from swarm_common.tcp_linger import LingerGuard, socket_fds, unlinger


def _linger(s: socket.socket) -> tuple[int, int]:
    on, secs = struct.unpack("ii", s.getsockopt(socket.SOL_SOCKET, socket.SO_LINGER, 8))
    return on, secs


@pytest.fixture
def tcp_pair() -> Iterator[tuple[socket.socket, socket.socket]]:
    """A connected loopback TCP pair, the client side with Zenoh's linger (on, 10 s)."""
    with socket.create_server(("127.0.0.1", 0)) as srv:
        cli = socket.create_connection(srv.getsockname())
        acc, _ = srv.accept()
    cli.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 10))
    yield cli, acc
    cli.close()
    acc.close()


def test_a_lingering_tcp_socket_is_turned_off_once_and_still_works(
    tcp_pair: tuple[socket.socket, socket.socket],
) -> None:
    cli, acc = tcp_pair
    assert _linger(cli) == (1, 10)
    assert unlinger(cli.fileno())
    assert _linger(cli)[0] == 0
    assert not unlinger(cli.fileno())  # already off: nothing to do
    cli.sendall(b"still open")  # the duplicate's close left the socket open
    assert acc.recv(64) == b"still open"


def test_what_is_not_a_lingering_tcp_socket_is_left_alone() -> None:
    r, w = os.pipe()
    try:
        assert not unlinger(r)  # not a socket
    finally:
        os.close(r)
        os.close(w)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
        assert not unlinger(udp.fileno())
    assert not unlinger(10**6)  # no such descriptor


def test_the_guard_clears_new_sockets_and_counts_them(
    tcp_pair: tuple[socket.socket, socket.socket],
) -> None:
    cli, acc = tcp_pair
    assert socket_fds()[cli.fileno()] == os.fstat(cli.fileno()).st_ino
    guard = LingerGuard(period_s=0.05)
    assert guard.scan() == 1 and guard.cleared == 1
    assert _linger(cli)[0] == 0
    acc.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 10))
    assert guard.scan() == 1  # one that got its linger later (a dial that connected)
    assert guard.scan() == 0 and guard.cleared == 2


def test_the_guard_thread_runs_and_stops(tcp_pair: tuple[socket.socket, socket.socket]) -> None:
    cli, _ = tcp_pair
    guard = LingerGuard(period_s=0.01).start()
    try:
        deadline = time.monotonic() + 5.0
        while _linger(cli)[0] and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _linger(cli)[0] == 0 and guard.cleared == 1
    finally:
        guard.stop()
    assert not guard._thread.is_alive()
