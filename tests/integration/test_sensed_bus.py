"""Sensed obstacles over real Zenoh: one companion's bus shares, another's hears; garbage on
a sensed key is dropped and counted (no fleet: two buses and a stranger, a few seconds)."""

from __future__ import annotations

import time

import pytest
import zenoh

from companion.bus.security import ZenohSecurity
from companion.bus.sensed_codec import MAX_SENSED_BYTES
from companion.bus.vocabulary import SwarmKeys
from companion.bus.zenoh_bus import SwarmBus, zenoh_config
from companion.config import ZenohConfig
from companion.mission.obstacles import CircleObstacle
from companion.mission.sensing import Sensed
from tests.integration.ports import PortBlock

pytestmark = pytest.mark.integration

PLAIN = ZenohSecurity(mode="plain")
DISC = CircleObstacle(centre=(100.0, 0.0), radius=20.0, margin=10.0, sensed=True)


def test_a_bus_shares_what_it_sensed_and_drops_garbage(ports: PortBlock) -> None:
    port = ports.zenoh
    keys = SwarmKeys("sensedbus")
    listen = ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"], security=PLAIN)
    connect = ZenohConfig(connect=[f"tcp/127.0.0.1:{port}"], security=PLAIN)
    rx = SwarmBus(listen, "sensedbus", 0, sensed=True)
    tx = SwarmBus(connect, "sensedbus", 1, sensed=True)
    stranger = zenoh.open(zenoh_config(connect, "x", "s"))
    try:
        deadline = time.monotonic() + 10.0
        while 1 not in rx.take().alive:  # the sender's link is up
            assert time.monotonic() < deadline
            time.sleep(0.05)
        stranger.put(keys.sensed(2), b"{not json")
        stranger.put(keys.sensed(3), b"x" * (MAX_SENSED_BYTES + 10))
        tx.publish_sensed([Sensed(4, DISC, 1_760_000_000.0)])
        got: dict[int, list[Sensed]] = {}
        rejects: dict[str, int] = {}
        deadline = time.monotonic() + 10.0
        while not got or len(rejects) < 2:
            assert time.monotonic() < deadline, (got, rejects)
            inbox = rx.take()
            got.update(inbox.sensed)
            rejects.update({k: v for k, v in inbox.rejects.items() if "sensed" in k})
            time.sleep(0.05)
        assert got == {1: [Sensed(4, DISC, 1_760_000_000.0)]}
        assert rejects == {"reject_sensed_sensed_json": 1, "reject_sensed_oversize": 1}
        assert tx.take().sensed == {}  # its own share is not heard back
    finally:
        stranger.close()
        tx.close()
        rx.close()
