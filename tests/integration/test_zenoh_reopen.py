"""Re-opening a companion's Zenoh session over real Zenoh on loopback: after either side of a
link re-opens, both hear each other again within a bound; and a companion deaf to one
present vehicle only (its state subscription narrowed to the other one, the shape of
eclipse-zenoh/zenoh#2806) notices, re-opens once and hears it again (no fleet: buses and one
companion on fakes, a few seconds)."""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest
import zenoh

from companion.bus.codec import StateMsg
from companion.bus.security import ZenohSecurity
from companion.bus.zenoh_bus import STATE_RING, SwarmBus
from companion.config import CompanionConfig, ZenohConfig
from companion.daemon import Companion
from swarm_common.geodesy import GeoPoint
from tests.integration.ports import PortBlock
from tests.unit.companion_fakes import FakeAutopilot, FakeClock

pytestmark = pytest.mark.integration

PLAIN = ZenohSecurity(mode="plain")
SWARM = "reopenbus"
HEARD_AGAIN_WITHIN = 10.0  # s after reopen() (measured: see docs/reliability.md)


def _state(vehicle: int, seq: int) -> StateMsg:
    return StateMsg(vehicle, 1, seq, 0.0, (5.0 * vehicle, 0.0, -8.0), (0.0,) * 3, 0.0, 0.0, 0, 0, 0)


def _buses(port: int, n: int) -> list[SwarmBus]:
    """Vehicle 0 listens on ``port``; the others connect to it."""
    listen = ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"], security=PLAIN, lease_ms=1000)
    connect = ZenohConfig(connect=[f"tcp/127.0.0.1:{port}"], security=PLAIN, lease_ms=1000)
    buses = [SwarmBus(listen, SWARM, 0)]
    try:
        buses += [SwarmBus(connect, SWARM, v) for v in range(1, n)]
    except BaseException:
        for b in buses:
            b.close()
        raise
    return buses


def _until(done: Callable[[], bool], timeout: float, tick: Callable[[], None]) -> float:
    """Seconds until ``done()`` (calling ``tick`` every 50 ms); fails past ``timeout``."""
    start = time.monotonic()
    while not done():
        assert time.monotonic() - start < timeout
        tick()
        time.sleep(0.05)
    return time.monotonic() - start


def test_after_either_side_reopens_both_hear_each_other_again(ports: PortBlock) -> None:
    a, b = buses = _buses(ports.zenoh, 2)
    seq = [0]
    heard: dict[int, int] = {}  # sender → newest seq heard by the other

    def exchange() -> None:
        seq[0] += 1
        for bus in buses:  # dropped while re-opening
            bus.publish_state(_state(bus.vehicle, seq[0]))
        for bus in buses:
            for msg in bus.take().states:
                heard[msg.vehicle] = max(heard.get(msg.vehicle, 0), msg.seq)

    try:
        _until(lambda: len(heard) == 2, 10.0, exchange)
        for bus in (b, a):  # the connecting side, then the listening one
            assert bus.reopen()
            mark = seq[0]
            took = _until(
                lambda mark=mark: min(heard.values()) > mark + 1, HEARD_AGAIN_WITHIN, exchange
            )
            print(f"vehicle {bus.vehicle} re-opened: both heard again after {took:.2f} s "
                  f"(its own swap {bus.last_reopen_s:.3f} s)")  # fmt: skip
            assert bus.counters["reopened"] == 1 and not bus.counters["reopen_failed"]
        assert {0, 1} <= a.take().alive and {0, 1} <= b.take().alive
    finally:
        for bus in buses:
            bus.close()


def test_a_companion_deaf_to_one_present_vehicle_reopens_once_and_hears_it(
    ports: PortBlock,
) -> None:
    cfg = CompanionConfig(zenoh=ZenohConfig(reopen_after=1.5))
    clock = FakeClock(time.monotonic())
    ap = FakeAutopilot(clock, GeoPoint(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt))
    ap.place(0.0, 0.0, 0.0)
    buses = _buses(ports.zenoh, 3)
    own, others = buses[0], buses[1:]
    c = Companion(cfg, 0, ap, own, clock)
    seq = [0]

    def tick() -> None:
        seq[0] += 1
        for bus in others:
            bus.publish_state(_state(bus.vehicle, seq[0]))
            bus.take()
        clock.t = time.monotonic()
        ap.telemetry.received = clock.t
        c.tick()

    def fresh(vid: int) -> bool:
        entry = c.table.entry(vid)
        return entry is not None and clock.t - entry.received < 0.2

    try:
        _until(lambda: fresh(1) and fresh(2), 10.0, tick)
        # The fault: our session keeps 1's token but no longer gets its states (only 2's).
        d = own._d
        assert d is not None
        at = next(k for k, sub in enumerate(d.subs) if sub is d.states)
        d.states.undeclare()
        d.states = d.subs[at] = d.session.declare_subscriber(
            own.keys.state(2), zenoh.handlers.RingChannel(STATE_RING)
        )
        _until(lambda: not fresh(1), 2.0, tick)
        took = _until(lambda: c.counters["zenoh_reopens"] == 1, 5.0, tick)
        print(f"re-open asked {took:.2f} s after 0.2 s without a state of vehicle 1")
        took = _until(lambda: fresh(1), HEARD_AGAIN_WITHIN, tick)
        print(f"vehicle 1 heard again {took:.2f} s after the re-open")
        end = time.monotonic() + 2.0
        while time.monotonic() < end:  # healed: no second re-open
            tick()
            time.sleep(0.05)
        assert c.counters["zenoh_reopens"] == 1 and c.status().zenoh_reopens == 1
        assert c.table.counters["left"] == 0  # presence held through the re-open
    finally:
        c.shutdown()
        for bus in others:
            bus.close()
