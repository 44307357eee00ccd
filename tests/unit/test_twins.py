"""Two live daemons under one vehicle id (companion.twins): each kept as an obstacle, the
conflict said and counted, and a companion that hears one under its own id holds."""

from __future__ import annotations

import logging
import socket
import time

import numpy as np
import pytest

from companion.bus.codec import ARMED, IN_RING, StateMsg
from companion.bus.interface import Inbox
from companion.bus.security import ZenohSecurity
from companion.bus.vocabulary import Command
from companion.bus.zenoh_bus import SwarmBus
from companion.config import CompanionConfig, ZenohConfig
from companion.daemon import TWIN_HOLD
from companion.mission.states import SAFETY_HOLD, SAFETY_RESUME, State
from companion.neighbours import NeighbourTable
from companion.observe import CommandGate, take_in
from companion.safety import OwnState
from companion.surroundings import surroundings
from companion.twins import TWIN_AFTER
from tests.unit.companion_fakes import FakeClock, companion
from tests.unit.test_companion_tick import _command, _neighbour, _parts, _tick, _to_form


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _state(vehicle: int, boot: int, seq: int, north: float) -> StateMsg:
    return StateMsg(vehicle, boot, seq, 0.0, (north, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, 0.0,
                    0, 0, ARMED | IN_RING)  # fmt: skip


def _own() -> OwnState:
    return OwnState(np.array([0.0, 0.0, -10.0]), np.zeros(3), 0.0)


def test_a_neighbour_id_flown_by_two_daemons_keeps_both_as_obstacles() -> None:
    """Vehicle 1 from two daemons (boots 500 and 501, 20 m apart): the later boot is the
    member, the earlier one an obstacle once it has kept speaking; before, it was refused
    (``old_boot``) and flew unseen."""
    clock = Clock()
    table = NeighbourTable(0, stale_after=1.0, clock=clock)
    cfg = CompanionConfig()
    refusals = []
    for seq in range(1, 6):
        clock.now += 0.1
        refusals += table.admit_all([_state(1, 500, seq, 10.0), _state(1, 501, seq, 30.0)])
    # boot 500 heard first, replaced at once; its next 4 states refused
    assert refusals == ["old_boot"] * (TWIN_AFTER - 1) + ["twin"] * (4 - TWIN_AFTER + 1)
    around = surroundings(table, frozenset({0, 1}), _own(), 0, cfg, clock.now)
    assert [e.msg.boot for e in around.members] == [501]
    assert around.obstacle_ids == [1]
    assert around.obstacles.offsets.tolist() == [[10.0, 0.0]]  # the twin, where it is
    assert [m.boot for m in table.twins.new] == [500]  # said once (the daemon logs it)
    clock.now += 30.0  # silent: still kept clear of, as a ghost is, until `clear`
    assert [g.msg.boot for g in table.twins] == [500]
    assert table.twins.clear() == 1 and list(table.twins) == []


def test_a_late_state_of_a_boot_replaced_by_a_restart_is_no_twin() -> None:
    clock = Clock()
    table = NeighbourTable(0, stale_after=1.0, clock=clock)
    assert table.admit(_state(1, 500, 7, 10.0)) is None
    clock.now += 0.1
    assert table.admit(_state(1, 501, 1, 10.0)) is None  # restarted
    assert table.admit(_state(1, 500, 8, 10.0)) == "old_boot"  # one late: a restart's
    assert list(table.twins) == [] and table.twins.new == []
    clock.now += 5.0  # the new boot silent: a replay of the old one is no twin either
    assert [table.admit(_state(1, 500, s, 10.0)) for s in (9, 10, 11)] == ["old_boot"] * 3
    assert list(table.twins) == []


def test_a_companion_hearing_its_own_id_from_another_daemon_holds_and_resumes() -> None:
    c = companion()
    _, bus = _parts(c)
    bus.alive = frozenset({0, 1})
    _to_form(c)
    seq = iter(range(1, 10_000))
    for _ in range(20):
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive))
    assert c.state is State.FORM
    other = _state(0, 9, 1, 25.0)  # our id, another daemon, 25 m north
    for k in range(round((c.cfg.safety.hold_after + 0.5) / 0.05)):
        twin = other._replace(seq=k + 1)
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive, twin=twin))
    assert c.state is State.HOLD and c.reason == SAFETY_HOLD
    assert c.counters["reject_twin_own"] > 0
    assert [g.msg.pos for g in c.table.twins] == [(25.0, 0.0, -10.0)]  # an obstacle
    resume_after = c.cfg.safety.resume_after
    assert resume_after is not None
    for _ in range(round((resume_after + 1.0) / 0.05)):  # silent, but within TWIN_HOLD
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive))
    assert c.state is State.HOLD
    for _ in range(round((resume_after + 5.0) / 0.05)):
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive))
    assert c.state is State.FORM and c.reason == SAFETY_RESUME


def test_the_second_daemon_is_said_once(caplog: pytest.LogCaptureFixture) -> None:
    c = companion()
    _, bus = _parts(c)
    caplog.set_level(logging.ERROR, "companion")
    for k in range(5):
        _tick(c, Inbox(alive=bus.alive, twin=_state(0, 9, k + 1, 25.0)))
    said = [r for r in caplog.records if "another companion flies under our id" in r.message]
    assert len(said) == 1


def test_the_bus_hears_another_session_on_its_own_key_but_never_its_own_echo() -> None:
    """Two real buses with one vehicle id in one Zenoh network: each takes the other's
    state as a twin; a bus alone never takes its own publication for one."""
    plain = ZenohSecurity(mode="plain")
    port = _free_port()
    a = SwarmBus(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"], security=plain), "twinbus", 1)
    b = SwarmBus(ZenohConfig(connect=[f"tcp/127.0.0.1:{port}"], security=plain), "twinbus", 1)
    try:
        deadline = time.monotonic() + 10.0
        twin_a = twin_b = None
        seq = 0
        while (twin_a is None or twin_b is None) and time.monotonic() < deadline:
            seq += 1
            a.publish_state(_state(1, 500, seq, 10.0))
            b.publish_state(_state(1, 501, seq, 30.0))
            time.sleep(0.05)
            twin_a = twin_a or a.take().twin
            twin_b = twin_b or b.take().twin
        assert twin_a is not None and twin_a.boot == 501
        assert twin_b is not None and twin_b.boot == 500
        table = NeighbourTable(1, 1.0)
        assert take_in(Inbox(twin=twin_a), table, CommandGate()).rejects == {"reject_twin_own": 1}
    finally:
        b.close()
    time.sleep(0.3)
    a.take()  # what b put before it closed
    try:  # alone: our own publications come back, never as a twin
        for s in range(seq + 1, seq + 20):
            a.publish_state(_state(1, 500, s, 10.0))
            time.sleep(0.02)
            assert a.take().twin is None
    finally:
        a.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_no_take_off_while_another_daemon_flies_under_our_id() -> None:
    """Both would climb into the one slot: the operator's start is refused while a second
    daemon under our id was heard within TWIN_HOLD, and taken once it is not."""
    c = companion()
    _, bus = _parts(c)
    _tick(c)
    _tick(c)
    assert c.state is State.READY
    for seq in (1, 2, 3):  # TWIN_AFTER of its states: a second daemon, not a stray state
        _tick(c, Inbox(alive=bus.alive, twin=_state(0, 9, seq, 25.0)))
    _tick(c, _command(Command.START, bus.alive))
    assert c.state is State.READY and c.counters["start_refused_twin"] == 1
    for _ in range(round(TWIN_HOLD / 0.05) + 2):
        _tick(c)
    _tick(c, _command(Command.START, bus.alive))
    assert c.state is State.CLIMB


# Reviewer's findings (session 15), each a test that failed before its fix.


def test_one_stray_state_on_our_key_neither_holds_us_nor_leaves_an_obstacle() -> None:
    """The flood benchmark's mutated payloads on our key decode: one of them held every
    vehicle and left an obstacle until ``clear``. A twin under our id takes TWIN_AFTER
    states of one boot with rising sequence numbers now."""
    c = companion()
    _, bus = _parts(c)
    bus.alive = frozenset({0, 1})
    _to_form(c)
    seq = iter(range(1, 10_000))
    _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive, twin=_state(0, 7, 1, 5.0)))
    for _ in range(60):  # 3 s, nothing more on our key
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive))
    assert c.state is State.FORM and list(c.table.twins) == []


def test_a_twin_that_outlives_the_boot_believed_is_heard_again() -> None:
    """The operator stops one of two twins (the later boot, believed by the others): the
    survivor was refused for good as an old boot and flew unseen behind a frozen obstacle.
    Now it is the vehicle again, where it is."""
    clock = FakeClock(100.0)
    table = NeighbourTable(0, stale_after=1.0, clock=clock)
    for s in range(1, 6):
        clock.t += 0.1
        table.admit_all([_state(1, 500, s, 10.0), _state(1, 501, s, 30.0)])
    assert [g.msg.boot for g in table.twins] == [500]
    whys: list[str | None] = []
    for s in range(6, 200):  # 501 stopped; 500 flies on, north 10 → 48.6 m
        clock.t += 0.05
        whys.append(table.admit(_state(1, 500, s, 10.0 + 0.2 * (s - 6))))
    assert whys[-1] is None and table.counters["twin_reinstated"] == 1
    assert [round(e.msg.pos[0], 1) for e in table.fresh()] == [48.6]
    assert list(table.twins) == []


def test_a_start_in_the_air_while_twinned_is_refused_too() -> None:
    """In hold, ``start`` resumes: both twins were sent toward the one slot."""
    c = companion()
    _, bus = _parts(c)
    bus.alive = frozenset({0, 1})
    _to_form(c)
    seq = iter(range(1, 10_000))
    for k in range(60):
        twin = _state(0, 9, k + 1, 25.0)
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive, twin=twin))
    assert c.state is State.HOLD
    start = _command(Command.START, bus.alive)
    _tick(c, Inbox(states=[_neighbour(next(seq))], commands=start.commands, alive=bus.alive,
                   twin=_state(0, 9, 100, 25.0)))  # fmt: skip
    assert c.state is State.HOLD and c.counters["start_refused_twin"] == 1


def test_a_restart_with_the_clock_back_is_not_left_an_obstacle_once_believed() -> None:
    """A daemon restarted within ``stale_after`` on a clock gone back is a twin for 5 s,
    then believed (companion.boots): it was also kept as an obstacle beside itself."""
    clock = FakeClock(100.0)
    table = NeighbourTable(0, stale_after=1.0, clock=clock)
    for s in range(1, 20):
        clock.t += 0.05
        table.admit(_state(1, 1000, s, 10.0))
    clock.t += 0.3
    whys: list[str | None] = []
    for s in range(1, 200):
        clock.t += 0.05
        whys.append(table.admit(_state(1, 700, s, 10.0 + 0.1 * s)))
    assert "twin" in whys and whys[-1] is None
    assert list(table.twins) == []
