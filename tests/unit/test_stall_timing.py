"""Neighbour states drained after a stall of ours are of unknown age: they are timed at the
drain before the stall, never fresh because they were taken late (companion.bus.drain_clock,
the bus, the table)."""

from __future__ import annotations

import time
from collections.abc import Callable

from companion.bus import codec
from companion.bus.codec import IN_RING, StateMsg
from companion.bus.drain_clock import arrival_bound, max_drain_gap
from companion.bus.interface import Inbox
from companion.bus.security import ZenohSecurity
from companion.bus.vocabulary import SwarmKeys
from companion.bus.zenoh_bus import SwarmBus
from companion.config import ZenohConfig
from companion.neighbours import NeighbourTable
from companion.observe import CommandGate, take_in


class Clock:
    """A monotonic clock that moves ``step`` s at every reading."""

    def __init__(self) -> None:
        self.now, self.step = 100.0, 0.0

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def _state(vehicle: int, seq: int) -> StateMsg:
    return StateMsg(vehicle, 1, seq, 0.0, (6.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0,
                    IN_RING)  # fmt: skip


def test_a_drain_after_a_long_gap_is_timed_at_the_drain_before() -> None:
    assert max_drain_gap(1.0, 0.05) == 0.25  # a quarter of stale_after at 20 Hz
    assert max_drain_gap(1.0, 0.2) == 0.4  # two periods at 5 Hz
    assert arrival_bound(10.2, 10.0, 0.25) is None  # the normal pace: timed now
    assert arrival_bound(13.0, 10.0, 0.25) == 10.0  # a stall: as if it came at 10.0


def test_the_table_keeps_a_state_of_unknown_age_as_old_as_it_may_be() -> None:
    clock = Clock()
    table = NeighbourTable(0, stale_after=1.0, clock=clock)
    assert table.admit_all([_state(1, 1), _state(2, 1)]) == []
    clock.now += 3.0  # we were stopped; vehicle 2 died meanwhile, its last state waited
    stalled_from = clock.now - 3.0
    assert table.admit_all([_state(1, 60), _state(2, 50)], {2: stalled_from}) == []
    assert [e.msg.vehicle for e in table.fresh()] == [1]  # 2's state is 3 s old: not fresh
    assert table.ghosts.ids() == [2] and table.counters["unknown_age"] == 1
    assert table.entry(1) is not None and table.entry(1).received == clock.now


def test_the_first_take_after_a_stall_gives_no_fresh_state() -> None:
    """A real bus, its clock injected: states drained after a 3 s gap come with the time
    of the drain before, and through the tick's ``take_in`` none of them is fresh."""
    clock = Clock()
    bus = SwarmBus(ZenohConfig(security=ZenohSecurity(mode="plain")), "stallbus", 1,
                   clock=clock)  # fmt: skip
    table = NeighbourTable(1, stale_after=1.0, clock=clock)
    gate = CommandGate()
    put, key = bus.session.put, SwarmKeys("stallbus").state(2)
    try:
        put(key, codec.encode(_state(2, 1)))
        first = _take_until(bus, lambda i: bool(i.states))
        assert first.unknown_age == {}  # drained at the loop's pace: timed now
        take_in(first, table, gate)
        assert [e.msg.vehicle for e in table.fresh()] == [2]
        clock.step = 3.0  # from now on every drain follows a 3 s gap
        put(key, codec.encode(_state(2, 2)))
        late = _take_until(bus, lambda i: bool(i.states))
        assert [m.seq for m in late.states] == [2]
        assert late.unknown_age[2] <= clock.now - 3.0
        clock.step = 0.0
        take_in(late, table, gate)
        assert table.entry(2) is not None and table.entry(2).msg.seq == 2  # its news kept
        assert table.fresh() == [] and table.ghosts.ids() == [2]  # before: fresh for 1 s
    finally:
        bus.close()


def test_a_state_decoded_at_a_look_before_the_stall_is_of_unknown_age_too() -> None:
    """A look between ticks (``poll_states``) decodes a state and keeps it for the tick's
    take; if we stall between the two, it is older still than what the drain after the gap
    brings, and must not be timed at the take."""
    clock = Clock()
    bus = SwarmBus(ZenohConfig(security=ZenohSecurity(mode="plain")), "stallbus", 1,
                   clock=clock)  # fmt: skip
    table = NeighbourTable(1, stale_after=1.0, clock=clock)
    put, key = bus.session.put, SwarmKeys("stallbus").state(2)
    try:
        put(key, codec.encode(_state(2, 1)))
        deadline = time.monotonic() + 5.0
        while not bus.poll_states() and time.monotonic() < deadline:  # the look
            time.sleep(0.02)
        looked_at = clock.now
        clock.now += 3.0  # stopped between the look and the tick; vehicle 2 died meanwhile
        inbox = bus.take()
        assert [m.seq for m in inbox.states] == [1]
        assert inbox.unknown_age == {2: looked_at}
        take_in(inbox, table, CommandGate())
        assert table.fresh() == [] and table.ghosts.ids() == [2]
    finally:
        bus.close()


def _take_until(bus: SwarmBus, done: Callable[[Inbox], bool], timeout: float = 5.0) -> Inbox:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        inbox = bus.take()
        if done(inbox):
            return inbox
        time.sleep(0.02)
    raise AssertionError("nothing arrived")


def test_a_live_neighbours_state_after_a_stall_is_timed_by_its_senders_stamps() -> None:
    """Timed a whole stall early, a live neighbour's newest state would be extrapolated
    that far ahead (its position, its progress); its sender's stamps say when it was sent."""
    clock = Clock()
    table = NeighbourTable(0, stale_after=1.0, clock=clock)
    live, dead = _state(1, 1)._replace(stamp=50.0), _state(2, 1)._replace(stamp=70.0)
    assert table.admit_all([live, dead]) == []
    before = clock.now
    clock.now += 0.7  # we were stopped; 1 went on sending, 2 died 0.1 s into the stall
    newest = live._replace(seq=15, stamp=50.65)  # sent 0.05 s before our drain
    last = dead._replace(seq=3, stamp=70.1)
    assert table.admit_all([newest, last], {1: before, 2: before}) == []
    e1, e2 = table.entry(1), table.entry(2)
    assert e1 is not None and e2 is not None
    assert abs(e1.received - (clock.now - 0.05)) < 1e-9  # not 0.7 s old
    assert abs(e2.received - (before + 0.1)) < 1e-9  # as old as its sender says
    far = live._replace(seq=30, stamp=1e9)  # a stamp far ahead: never newer than now
    clock.now += 0.7
    assert table.admit_all([far], {1: clock.now - 0.7}) == []
    assert table.entry(1).received == clock.now  # type: ignore[union-attr]
