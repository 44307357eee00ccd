"""How often the daemon wakes between two ticks: every wait is counted on a simulated
timeline (the fake clock moves by what each wait would have slept, states arrive at set
times), so the tests count wake-ups, not milliseconds."""

from __future__ import annotations

import os
import select as select_module
import threading
from collections.abc import Callable, Sequence
from typing import Any

import pytest

from companion import daemon as daemon_module
from companion.bus.codec import StateMsg
from companion.daemon import WAKE_MERGE, Companion
from companion.urgency import LOOK_GAP, watch_window
from tests.unit.companion_fakes import FakeBus, FakeClock
from tests.unit.test_early_tick import _flying, _msg


class Timeline:
    """The kernel's side of the daemon's waits: ``select`` and the stop event's ``wait``
    advance the fake clock to the end of the wait, or to the first event (a state arriving,
    a datagram from the autopilot) that makes one of the descriptors waited on readable.
    Each wait is recorded as (at, how long asked, what ended it)."""

    def __init__(self, clock: FakeClock, bus: FakeBus, end: float) -> None:
        self.clock, self.bus, self.end = clock, bus, end
        self.events: list[tuple[float, Callable[[], None]]] = []
        self.waits: list[tuple[float, float, str]] = []
        self.stop = _TimelineStop(self)

    def at(self, when: float, fire: Callable[[], None]) -> None:
        self.events = sorted([*self.events, (when, fire)], key=lambda e: e[0])

    def arrive(self, when: float, msg: StateMsg) -> None:
        self.at(when, lambda: self.bus.arrive(msg))

    def sleep(self, timeout: float, fds: Sequence[int]) -> list[int]:
        start = self.clock.t
        until = start + max(timeout, 0.0)
        ready = select_module.select(list(fds), [], [], 0)[0]
        while not ready and self.events and self.events[0][0] <= until:
            when, fire = self.events.pop(0)
            self.clock.t = max(when, start)
            fire()
            ready = select_module.select(list(fds), [], [], 0)[0]
        if not ready:
            self.clock.t = until
        self.waits.append((start, timeout, "fd" if ready else "timeout"))
        if self.clock.t >= self.end:
            self.stop.set()
        return ready

    def select(self, r: list[int], w: list[int], x: list[int], timeout: float) -> Any:
        return self.sleep(timeout, r), [], []


class _TimelineStop(threading.Event):
    def __init__(self, timeline: Timeline) -> None:
        super().__init__()
        self.timeline = timeline

    def wait(self, timeout: float | None = None) -> bool:
        self.timeline.sleep(timeout or 0.0, [])
        return self.is_set()


def _at(x: Any) -> Any:
    return pytest.approx(x, abs=1e-6)  # the fake clock's times, to well below the gaps


def _timeline(c: Companion, monkeypatch: pytest.MonkeyPatch) -> tuple[Timeline, list[float]]:
    """A timeline to the next tick and beyond; the times at which the bus was looked at
    and states were found."""
    bus = c.bus
    assert isinstance(bus, FakeBus) and isinstance(c.clock, FakeClock)
    t = Timeline(c.clock, bus, c.last_tick_at + 2 * c.dt)
    monkeypatch.setattr(daemon_module, "select", t)
    found: list[float] = []  # when a look found states; -1: a look that found none
    real = bus.poll_states

    def poll() -> list[StateMsg]:
        fresh = real()
        found.append(c.clock() if fresh else -1.0)
        return fresh

    bus.poll_states = poll  # type: ignore[method-assign]
    return t, found


def test_states_that_came_before_the_window_are_looked_at_as_it_opens_in_one_wake_up(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    c, ap, _bus = _flying()
    t, found = _timeline(c, monkeypatch)
    opens, _ = watch_window(c.last_tick_at, c.last_tick_at + c.dt, c.dt)
    t.arrive(c.last_tick_at + 0.001, _msg(20.0, stamp=ap.clock.t, seq=2))  # not urgent
    assert c._between_ticks(c.last_tick_at + c.dt, t.stop) is None
    assert found == [_at(opens)]  # judged as the window opened
    # No wait returned at once because of a state that was already there: the look
    # followed the wait for the window's start directly.
    assert [w for w in t.waits if w[2] == "fd" and w[1] > 0 and w[0] >= opens] == []
    assert ap.clock.t == _at(c.last_tick_at + c.dt)  # the periodic tick is due


def test_an_urgent_state_found_at_a_gaps_end_runs_its_early_tick_there(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    c, ap, _bus = _flying()
    t, found = _timeline(c, monkeypatch)
    opens, _ = watch_window(c.last_tick_at, c.last_tick_at + c.dt, c.dt)
    first = opens + 0.002
    t.arrive(first, _msg(20.0, stamp=first, seq=2))  # not urgent: a gap begins
    t.arrive(first + 0.001, _msg(21.0, stamp=first + 0.001, seq=3))  # urgent, in the gap
    assert c._between_ticks(c.last_tick_at + c.dt, t.stop) == "departed"
    assert found == _at([first, first + LOOK_GAP * c.dt])
    assert ap.clock.t == _at(first + LOOK_GAP * c.dt)


def test_no_wake_up_for_a_look_that_would_come_as_the_window_closes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    c, _ap, _bus = _flying()
    t, found = _timeline(c, monkeypatch)
    deadline = c.last_tick_at + c.dt
    _, closes = watch_window(c.last_tick_at, deadline, c.dt)
    at = closes - LOOK_GAP * c.dt + WAKE_MERGE / 2  # its gap would end after the window
    t.arrive(at, _msg(20.0, stamp=at, seq=2))
    assert c._between_ticks(deadline, t.stop) is None
    assert found == [_at(at)]
    after = [w for w in t.waits if w[0] >= at]
    assert len(after) == 1 and after[0][0] + after[0][1] == _at(deadline)


def _datagrams(c: Companion, t: Timeline) -> Callable[[float], None]:
    """Give the fake autopilot a descriptor; the returned function sends it a datagram."""
    r, w = os.pipe()
    ap = c.autopilot
    ap.fileno = lambda: r  # type: ignore[method-assign]
    ap.receive = lambda: os.read(r, 64) and None  # type: ignore[method-assign]
    return lambda when: t.at(when, lambda: os.write(w, b"\x01") and None)


def test_a_look_due_within_the_merge_of_a_wake_up_is_taken_in_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    for ahead, looked_at in ((WAKE_MERGE / 2, -WAKE_MERGE / 2), (3 * WAKE_MERGE, 0.0)):
        c, ap, _bus = _flying()
        t, found = _timeline(c, monkeypatch)
        datagram = _datagrams(c, t)
        opens, _ = watch_window(c.last_tick_at, c.last_tick_at + c.dt, c.dt)
        t.arrive(c.last_tick_at + 0.001, _msg(20.0, stamp=ap.clock.t, seq=2))
        datagram(opens - ahead)  # the autopilot wakes us just before the window opens
        c._between_ticks(c.last_tick_at + c.dt, t.stop)
        assert found == [_at(opens + looked_at)]
        timer_at_opens = any(w[2] == "timeout" and w[0] + w[1] == _at(opens)
                             for w in t.waits)  # fmt: skip
        assert timer_at_opens == (looked_at == 0.0)  # none for the window's start
