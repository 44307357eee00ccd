"""SwarmBus.reopen on one local session (no ports): it never blocks or raises, drops what is
published meanwhile, keeps presence until confirmed, retries a failed open, and closes clean."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh

from companion.bus import zenoh_bus
from companion.bus.codec import StateMsg
from companion.bus.security import ZenohSecurity
from companion.bus.zenoh_bus import SwarmBus
from companion.config import ZenohConfig

CFG = ZenohConfig(security=ZenohSecurity(mode="plain"), lease_ms=500)


def _state(seq: int) -> StateMsg:
    return StateMsg(1, 1, seq, 0.0, (1.0, 2.0, -8.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, 0)


def _wait(done: Callable[[], bool], timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline
        time.sleep(0.01)


@pytest.fixture
def bus() -> Iterator[SwarmBus]:
    b = SwarmBus(CFG, "unitreopen", 1)
    yield b
    b.close()


def _swapped(bus: SwarmBus) -> bool:
    return bus.counters["reopened"] > 0


def test_reopen_swaps_the_session_and_declares_everything_again(bus: SwarmBus) -> None:
    _wait(lambda: 1 in bus.take().alive)  # our own token, delivered locally
    old = bus.session
    assert bus.reopen()
    assert not bus.reopen()  # one at a time
    bus.publish_state(_state(1))  # dropped or sent: never raises
    _wait(lambda: _swapped(bus))
    assert bus.session is not old and bus.last_reopen_s < 5.0
    assert bus.take().alive == frozenset({1})  # kept through the swap, confirmed since
    bus.session.put(bus.keys.state(2), zenoh_bus.codec.encode(_state(1)._replace(vehicle=2)))
    _wait(lambda: [m.vehicle for m in bus.poll_states()] == [2])  # subscribed again
    assert bus.reopen()  # the next one may start
    _wait(lambda: bus.counters["reopened"] == 2)


def test_presence_not_confirmed_by_the_new_session_is_a_leave(bus: SwarmBus) -> None:
    _wait(lambda: 1 in bus.take().alive)
    with bus._lock:
        bus._alive.add(5)  # a token the old session had and the new one never shows
    assert bus.reopen()
    _wait(lambda: _swapped(bus))
    _wait(lambda: 5 in bus.take().left, timeout=3.0)  # after 2 × lease (1 s here)
    assert 5 not in bus.take().alive and 1 in bus.take().alive


def test_a_failed_open_is_counted_and_retried(
    bus: SwarmBus, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_open = zenoh.open
    calls = []

    def flaky(cfg: Any) -> Any:
        calls.append(1)
        if len(calls) == 1:
            raise zenoh.ZError("no")
        return real_open(cfg)

    monkeypatch.setattr(zenoh_bus.zenoh, "open", flaky)
    monkeypatch.setattr(zenoh_bus, "REOPEN_RETRY", 0.05)
    assert bus.reopen()
    _wait(lambda: _swapped(bus))
    assert bus.counters["reopen_failed"] == 1 and len(calls) == 2


def test_close_during_a_reopen_leaves_nothing_open(monkeypatch: pytest.MonkeyPatch) -> None:
    b = SwarmBus(CFG, "unitreopen", 1)

    def never(cfg: Any) -> Any:
        raise zenoh.ZError("down")

    monkeypatch.setattr(zenoh_bus.zenoh, "open", never)
    assert b.reopen()
    _wait(lambda: b.counters["reopen_failed"] >= 1)
    b.publish_state(_state(1))  # no session: dropped
    assert b.counters["dropped_reopening"] >= 1
    b.close()  # the retry loop ends
    worker = b._reopener
    assert worker is not None and not worker.is_alive()
    assert not b.reopen()
