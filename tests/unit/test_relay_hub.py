"""The one-process delaying relay: its scheduling (pure) and the hub on loopback (ephemeral
ports, no namespace): the delay each way, the order, a failed or ended connection."""

from __future__ import annotations

import math
import random
import socket
import struct
import threading
import time
from collections.abc import Iterator

import pytest

from swarm_tools.netbed.delayline import DelayLine, wake_at
from swarm_tools.netbed.hub import Hub, Link


def test_chunks_leave_in_order_per_direction_and_only_once_due() -> None:
    line: DelayLine[str] = DelayLine(0.2)
    rng = random.Random(3)
    sent: dict[str, list[bytes]] = {"a": [], "b": [], "c": []}
    now = 10.0
    for k in range(300):
        key = rng.choice("abc")
        now += rng.uniform(0.0, 0.003)
        data = f"{k}".encode()
        assert line.push(key, now, data) == pytest.approx(now + 0.2)
        sent[key].append(data)
    assert line.pop_due(10.19) == {}  # nothing before its delay
    got: dict[str, list[bytes]] = {"a": [], "b": [], "c": []}
    t = 10.0
    while len(line):
        t += 0.01
        for key, chunks in line.pop_due(t).items():
            got[key] += chunks
    assert got == sent and line.held == 0


def test_pop_due_returns_everything_due_and_keeps_the_rest() -> None:
    line: DelayLine[int] = DelayLine(1.0)
    line.push(1, 0.0, b"ab")
    line.push(2, 0.5, b"c")
    line.push(1, 0.6, b"")  # direction 1's end, after its bytes
    assert line.next_due() == 1.0 and line.held == 3
    assert line.pop_due(1.55) == {1: [b"ab"], 2: [b"c"]}
    assert line.pop_due(1.6) == {1: [b""]} and line.next_due() is None


def test_drop_forgets_one_direction_only() -> None:
    line: DelayLine[str] = DelayLine(0.1)
    for k in range(5):
        line.push("gone", k * 0.01, b"xx")
        line.push("kept", k * 0.01, b"y")
    line.drop("gone")
    assert line.held == 5 and line.pop_due(9.0) == {"kept": [b"y"] * 5}


def test_a_negative_delay_is_refused() -> None:
    with pytest.raises(ValueError):
        DelayLine(-0.1)
    with pytest.raises(ValueError):
        DelayLine(math.nan)


@pytest.mark.parametrize("due", [0.0, 0.2, 0.2049, 1.0001, 7.3])
def test_a_wake_up_is_never_early_and_at_most_a_tick_late(due: float) -> None:
    at = wake_at(due, 0.005)
    assert due <= at < due + 0.005 + 1e-9
    assert wake_at(due, 0.0) == due
    assert wake_at(None, 0.005) == math.inf


@pytest.fixture
def hub_to_server() -> Iterator[tuple[Hub, socket.socket]]:
    """A hub (200 ms) on loopback in front of a listening server; both on ephemeral ports."""
    srv = socket.create_server(("127.0.0.1", 0))
    hub = Hub([Link(None, ("127.0.0.1", 0), srv.getsockname())], 0.2, tick=0.005)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            hub.step()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    yield hub, srv
    stop.set()
    th.join(2.0)
    hub.close()
    srv.close()


def _timed_recv(s: socket.socket, n: int) -> tuple[bytes, float]:
    t0 = time.monotonic()
    got = b""
    s.settimeout(5.0)
    while len(got) < n and (data := s.recv(n - len(got))):
        got += data
    return got, time.monotonic() - t0


def test_the_hub_delays_each_direction_in_order_and_ends_the_partner(
    hub_to_server: tuple[Hub, socket.socket],
) -> None:
    hub, srv = hub_to_server
    with socket.create_connection(hub.addresses[0], timeout=5.0) as c:
        s, _ = srv.accept()
        with s:
            c.sendall(b"hello")
            got, took = _timed_recv(s, 5)
            assert got == b"hello" and 0.2 <= took < 1.5  # upper bound: not stuck (load)
            s.sendall(b"back")
            got, took = _timed_recv(c, 4)
            assert got == b"back" and 0.2 <= took < 1.5
            big = bytes(range(256)) * 4000  # many chunks: order and completeness
            threading.Thread(target=c.sendall, args=(big,), daemon=True).start()
            assert _timed_recv(s, len(big))[0] == big
            c.close()
            end, took = _timed_recv(s, 1)
            assert end == b"" and took >= 0.19  # the end, delayed like the bytes


def test_a_connection_the_far_end_refuses_closes_its_partner() -> None:
    free = socket.create_server(("127.0.0.1", 0))
    refused = free.getsockname()
    free.close()  # nothing listens there now
    hub = Hub([Link(None, ("127.0.0.1", 0), refused)], 0.2)
    try:
        with socket.create_connection(hub.addresses[0], timeout=5.0) as c:
            c.settimeout(0.05)
            deadline = time.monotonic() + 5.0
            end = None
            while end is None and time.monotonic() < deadline:
                hub.step(time.monotonic())
                try:
                    end = c.recv(10)
                except TimeoutError:
                    continue
                except ConnectionResetError:
                    end = b""
            assert end == b""
    finally:
        hub.close()


def test_connections_reset_mid_stream_leave_the_hub_serving(
    hub_to_server: tuple[Hub, socket.socket],
) -> None:
    hub, srv = hub_to_server
    for _ in range(5):  # each sends, then resets (linger 0) before its bytes are due
        c = socket.create_connection(hub.addresses[0], timeout=5.0)
        c.sendall(b"x" * 1000)
        c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        c.close()
        srv.accept()[0].close()  # and the far end goes too
    with socket.create_connection(hub.addresses[0], timeout=5.0) as c:
        s, _ = srv.accept()
        with s:
            c.sendall(b"still")
            assert _timed_recv(s, 5)[0] == b"still"
