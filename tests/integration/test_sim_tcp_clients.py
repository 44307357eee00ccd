"""A vehicle's TCP port serves at most MAX_TCP_CLIENTS clients (ArduPilot SITL serves one a
serial port): more are closed at once and counted. Before, each of a few hundred idle
connections had its own telemetry streams and put the simulator a minute behind real time,
for every vehicle."""

from __future__ import annotations

import socket
import time

import pytest

from sim_bridge.link import MAX_TCP_CLIENTS
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for

pytestmark = pytest.mark.integration


def _closed_by_peer(s: socket.socket, timeout: float = 2.0) -> bool:
    """True when the peer closed (EOF); False while it stays open (only frames arrive)."""
    s.settimeout(0.1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if s.recv(65536) == b"":
                return True
        except TimeoutError:
            continue
        except ConnectionResetError:
            return True
    return False


def test_clients_beyond_the_limit_are_closed_and_a_freed_place_is_served(
    ports: PortBlock,
) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="ardupilot", ports={"tcp": ports.tcp})
    with running(cfg) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        served = [
            socket.create_connection(("127.0.0.1", ports.tcp)) for _ in range(MAX_TCP_CLIENTS)
        ]
        extra = [socket.create_connection(("127.0.0.1", ports.tcp)) for _ in range(3)]
        try:
            assert all(_closed_by_peer(s) for s in extra)
            assert ft.call(lambda: ap.counters["tcp_refused"]) == 3
            assert not _closed_by_peer(served[0], 0.5)
            tcp_links = ft.call(lambda: [n for n in ap.mavlink.links if n.startswith("tcp")])
            assert len(tcp_links) == MAX_TCP_CLIENTS
            served.pop().close()  # a place freed: the next client is served
            links = lambda: sum(n.startswith("tcp") for n in ap.mavlink.links)  # noqa: E731
            assert wait_for(lambda: ft.call(links) == MAX_TCP_CLIENTS - 1, 3.0)
            served.append(socket.create_connection(("127.0.0.1", ports.tcp)))
            assert not _closed_by_peer(served[-1], 0.5)
            assert ft.call(links) == MAX_TCP_CLIENTS
        finally:
            for s in served + extra:
                s.close()
