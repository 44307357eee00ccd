"""The web monitor's HTTP server out of file descriptors: a client it cannot serve is closed
at once and counted. The standard server's ``accept`` failed, it returned, and the same
waiting client woke it again at once: a whole core spent until a descriptor was free, the
client never told (the limit: tests/unit/fd_fakes.py)."""

from __future__ import annotations

import socket
from http.server import BaseHTTPRequestHandler

import pytest

from swarm_tools.web.server import _Server
from tests.unit.fd_fakes import Limit, Sock, Spare


def test_a_client_past_the_limit_is_closed_and_counted() -> None:
    httpd = _Server(("127.0.0.1", 0), BaseHTTPRequestHandler)
    real = httpd.socket
    limit = Limit()
    limit.free = 1
    assert httpd.spare is not None
    httpd.spare.release()
    httpd.spare = Spare(limit)  # holds the last descriptor
    httpd.socket = Sock(real, limit)  # type: ignore[assignment]
    clients = [socket.create_connection(real.getsockname(), timeout=5) for _ in range(2)]
    try:
        for _ in clients:
            httpd._handle_request_noblock()  # what serve_forever calls when readable
        assert httpd.refused == 2
        assert [c.recv(1) for c in clients] == [b"", b""]  # closed, not left waiting
        assert httpd.spare.fd is not None and limit.free == 0
    finally:
        for c in clients:
            c.close()
        httpd.socket = real
        httpd.server_close()


def test_a_busy_port_is_an_os_error_not_a_missing_spare() -> None:
    """A bind that fails closes the server before it listens: there is no spare to let go,
    and the error the monitor reports is the port's."""
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    try:
        with pytest.raises(OSError):  # before: AttributeError (no spare), the port's error hidden
            _Server(busy.getsockname(), BaseHTTPRequestHandler)
    finally:
        busy.close()
