"""A vehicle's TCP port out of file descriptors (sim_bridge.tcp_accept): the clients that
cannot have one are closed at once and counted, without a busy loop; nothing else is
touched (the limit: tests/unit/fd_fakes.py)."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator

import pytest

from sim_bridge.tcp_accept import Listener
from tests.unit.fd_fakes import Limit, Sock, Spare


@pytest.fixture
def loop() -> Iterator[asyncio.AbstractEventLoop]:
    lp = asyncio.new_event_loop()
    yield lp
    lp.close()


def _at_the_limit(loop: asyncio.AbstractEventLoop) -> tuple[Listener, Sock, list[str]]:
    limit = Limit()
    limit.free = 1  # the spare takes the last one
    events: list[str] = []
    listener = Listener(loop, ("127.0.0.1", 0), asyncio.Protocol, Spare(limit),
                        lambda: events.append("refused"))  # fmt: skip
    sock = Sock(listener.sock, limit)
    listener.sock = sock  # type: ignore[assignment]
    assert limit.free == 0 and listener.spare.fd is not None
    return listener, sock, events


def _clients(port: int, n: int) -> list[socket.socket]:
    out = [socket.create_connection(("127.0.0.1", port), timeout=5) for _ in range(n)]
    for c in out:
        c.settimeout(5)
    return out


def test_clients_past_the_limit_are_closed_at_once_and_counted(
    loop: asyncio.AbstractEventLoop,
) -> None:
    listener, sock, events = _at_the_limit(loop)
    clients = _clients(sock.sock.getsockname()[1], 3)
    try:
        listener._ready()  # what the loop calls when the port is readable
        assert events == ["refused"] * 3
        assert [c.recv(1) for c in clients] == [b""] * 3  # closed, not left waiting
        assert listener.spare.fd is not None and sock.limit.free == 0  # held again
        assert sock.accepts == 3 * 2 + 2  # then one EMFILE and an empty backlog: no more
        assert not listener._paused
    finally:
        for c in clients:
            c.close()
        listener.close()


def test_a_client_below_the_limit_is_served(loop: asyncio.AbstractEventLoop) -> None:
    listener, sock, events = _at_the_limit(loop)
    sock.limit.free = 5
    made: list[asyncio.BaseTransport] = []

    class _Seen(asyncio.Protocol):
        def connection_made(self, transport: asyncio.BaseTransport) -> None:
            made.append(transport)

    listener.factory = _Seen
    sock.accept = lambda: sock.sock.accept()  # type: ignore[method-assign]
    client = _clients(sock.sock.getsockname()[1], 1)[0]
    try:
        listener._ready()
        loop.run_until_complete(listener.wait_closed())  # the client's transport is made
        assert len(made) == 1 and events == []
    finally:
        for t in made:
            t.close()
        loop.run_until_complete(asyncio.sleep(0))
        client.close()
        listener.close()


def test_without_even_the_spare_it_stops_listening_for_a_while(
    loop: asyncio.AbstractEventLoop,
) -> None:
    listener, sock, events = _at_the_limit(loop)
    listener.spare.fd, sock.limit.free = None, 0  # the spare could not be taken back
    client = _clients(sock.sock.getsockname()[1], 1)[0]
    try:
        listener._ready()
        assert listener._paused and sock.accepts == 1 and events == []  # no busy loop
    finally:
        client.close()
        listener.close()
