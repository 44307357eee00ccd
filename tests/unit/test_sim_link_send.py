"""MavlinkLink.send: with and without peers, faults or the tap, frames are numbered and
made alike, and a frame is pymavlink's whether or not the tap is on."""

from __future__ import annotations

import asyncio
import random
from typing import Any

from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.faults import LinkFaults
from sim_bridge.link import MavlinkLink
from sim_bridge.mavlink import mav
from sim_bridge.personas import PERSONAS
from sim_bridge.wiretap import WireTap
from swarm_common.geodesy import GeoPoint

REMOTE = ("127.0.0.2", 14540)


class _Wire:
    def __init__(self) -> None:
        self.out: list[tuple[bytes, Any]] = []

    def sendto(self, buf: bytes, addr: Any) -> None:
        self.out.append((buf, addr))

    def is_closing(self) -> bool:
        return False

    def get_write_buffer_size(self) -> int:
        return 0


def _link(tap: WireTap) -> tuple[MavlinkLink, _Wire]:
    ap = Autopilot(5, PERSONAS["px4"](), GeoPoint(47.0, 8.0, 400.0), SimAutopilotSettings(), 0.0)
    asyncio.set_event_loop(loop := asyncio.new_event_loop())
    try:
        link = MavlinkLink(4, "api", ap, REMOTE, tap, LinkFaults(), lambda: 1.0, random.Random(0))
    finally:
        loop.close()
    wire = _Wire()
    link.transport = wire  # type: ignore[assignment]
    link.sock = wire  # type: ignore[assignment]
    return link, wire


def _frames(tap: WireTap, peer: bool) -> list[tuple[bytes, Any]]:
    link, wire = _link(tap)
    enc = link.ap.encoder
    for k in range(300):  # past 255: the sequence wraps
        if peer and k == 150:
            link.datagram_received(b"\x00", ("127.0.0.1", 40000))  # garbage, but a peer
        link.send(enc.attitude_encode(k, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
    return wire.out


def test_short_and_full_path_send_the_same_frames() -> None:
    short = _frames(WireTap(0), peer=False)
    tapped = _frames(WireTap(10), peer=False)  # the tap forces the full path
    assert short == tapped and len(short) == 300
    parser = mav.MAVLink(None)
    seqs = [parser.parse_char(buf).get_seq() for buf, _ in short]
    assert seqs == [k % 256 for k in range(300)] and {a for _, a in short} == {REMOTE}
    with_peer = _frames(WireTap(0), peer=True)  # the peer: the full path from frame 150 on
    to_remote = [buf for buf, a in with_peer if a == REMOTE]
    assert to_remote == [buf for buf, _ in short]
    assert len(with_peer) == 300 + 150
