"""A vehicle's TCP clients are bounded: a client that leaves its frames unread costs at most
:data:`MAX_TCP_BUFFERED` bytes (then frames are dropped, counted), and a refused client
never becomes a link. Before, a client that never read grew the simulator ~70 MB an hour."""

from __future__ import annotations

from typing import Any

from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.link import MAX_TCP_BUFFERED, TcpClientLink
from sim_bridge.personas import PERSONAS
from sim_bridge.wiretap import WireTap
from swarm_common.geodesy import GeoPoint


class _Stream:
    """An asyncio transport whose peer never reads: everything written stays buffered."""

    def __init__(self) -> None:
        self.buffered = 0
        self.closed = False

    def write(self, data: bytes) -> None:
        self.buffered += len(data)

    def get_write_buffer_size(self) -> int:
        return self.buffered

    def is_closing(self) -> bool:
        return self.closed

    def close(self) -> None:
        self.closed = True


def _client(register: Any) -> tuple[TcpClientLink, Autopilot]:
    ap = Autopilot(1, PERSONAS["px4"](), GeoPoint(47.0, 8.0, 400.0), SimAutopilotSettings(), 0.0)
    return TcpClientLink(0, ap, WireTap(0), lambda: 1.0, register, lambda _: None), ap


def test_a_client_that_never_reads_costs_a_bounded_buffer() -> None:
    link, ap = _client(lambda _: "tcp1")
    stream = _Stream()
    link.connection_made(stream)  # type: ignore[arg-type]
    msg = ap.encoder.attitude_encode(0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    for _ in range(20_000):  # about 800 kB of frames
        link.send(msg)
    assert stream.buffered <= MAX_TCP_BUFFERED + 300  # one frame past the mark at most
    assert ap.counters["tcp_send_dropped"] > 15_000


def test_a_refused_client_is_closed_and_never_a_link() -> None:
    link, ap = _client(lambda _: "")
    stream = _Stream()
    link.connection_made(stream)  # type: ignore[arg-type]
    assert stream.closed and link.transport is None and not link.name
    link.data_received(ap.encoder.heartbeat_encode(6, 8, 0, 0, 4).pack(ap.encoder))
    link.send(ap.encoder.heartbeat_encode(2, 12, 0, 0, 3))
    assert ap.counters["rx"] == 0 and stream.buffered == 0
