"""The fleet's outbox: a step's UDP frames go out together at its end, the same frames in
the same order as sent one by one; a frame made outside a step goes out at once."""

from __future__ import annotations

import asyncio
import random
from typing import Any

from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.faults import LinkFaults
from sim_bridge.link import MavlinkLink, Outbox
from sim_bridge.personas import PERSONAS
from sim_bridge.wiretap import WireTap
from swarm_common.geodesy import GeoPoint

REMOTE = ("127.0.0.2", 14540)


class _Wire:
    def __init__(self, out: list[tuple[int, bytes, Any]], tag: int) -> None:
        self.out, self.tag = out, tag
        self.closing = False

    def sendto(self, buf: bytes, addr: Any) -> None:
        self.out.append((self.tag, buf, addr))

    def is_closing(self) -> bool:
        return self.closing

    def get_write_buffer_size(self) -> int:
        return 0


def _links(outbox: Outbox | None, out: list[tuple[int, bytes, Any]]) -> list[MavlinkLink]:
    asyncio.set_event_loop(loop := asyncio.new_event_loop())
    links = []
    try:
        for i in range(3):
            ap = Autopilot(
                i + 1, PERSONAS["px4"](), GeoPoint(47.0, 8.0, 400.0), SimAutopilotSettings(), 0.0
            )
            link = MavlinkLink(
                i, "api", ap, REMOTE, WireTap(0), LinkFaults(), lambda: 1.0, random.Random(0),
                outbox=outbox,
            )  # fmt: skip
            link.transport = link.sock = _Wire(out, i)  # type: ignore[assignment]
            links.append(link)
    finally:
        loop.close()
    return links


def _send_round(links: list[MavlinkLink], k: int) -> None:
    for link in links:
        enc = link.ap.encoder
        link.send(enc.attitude_encode(k, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
        link.send(enc.heartbeat_encode(2, 12, 0, 0, 3, 3))


def test_a_step_sends_at_its_end_what_single_sends_would() -> None:
    direct: list[tuple[int, bytes, Any]] = []
    plain = _links(None, direct)
    boxed_out: list[tuple[int, bytes, Any]] = []
    outbox = Outbox()
    boxed = _links(outbox, boxed_out)
    for k in range(4):
        _send_round(plain, k)
        outbox.open = True
        _send_round(boxed, k)
        assert len(boxed_out) == 6 * k  # nothing out before the step's end
        outbox.flush()
        assert not outbox.open and not outbox.frames
    assert boxed_out == direct and len(direct) == 24


def test_outside_a_step_and_closed_transports() -> None:
    out: list[tuple[int, bytes, Any]] = []
    outbox = Outbox()
    links = _links(outbox, out)
    _send_round(links, 0)  # the outbox is closed: at once
    assert len(out) == 6
    outbox.open = True
    _send_round(links, 1)
    links[1].transport.closing = True  # type: ignore[union-attr]  # closed meanwhile: dropped
    outbox.flush()
    assert [tag for tag, _, _ in out[6:]] == [0, 0, 2, 2]


class _Broken(_Wire):
    def sendto(self, buf: bytes, addr: Any) -> None:
        raise RuntimeError("transport gone")


def test_one_failing_send_costs_only_its_own_frame() -> None:
    out: list[tuple[int, bytes, Any]] = []
    outbox = Outbox()
    links = _links(outbox, out)
    links[1].transport = links[1].sock = _Broken(out, 1)  # type: ignore[assignment]
    outbox.open = True
    _send_round(links, 0)
    outbox.flush()
    assert [tag for tag, _, _ in out] == [0, 0, 2, 2]
    assert links[1].ap.counters["send_failed"] == 2 and not outbox.frames
