"""``swarm cmd``'s send-and-wait: a vehicle heard only after the command went out is told again
(the same id), and one that acknowledged is not told twice. Fake time, fake watcher."""

from __future__ import annotations

from collections.abc import Iterable
from types import SimpleNamespace
from typing import cast

import pytest

from companion.mission.states import Command
from swarm_tools import operator
from swarm_tools.fleet.watcher import REPEAT_S, SwarmWatcher

STATUS_DELAY = 0.5  # s from a command reaching a vehicle to its acknowledging status


class FakeWatcher:
    """Vehicle 1 is heard ``late`` s after the start; a vehicle acknowledges what reached it
    ``STATUS_DELAY`` later."""

    def __init__(self, clock: list[float], roster: Iterable[int] = (), late: float = 0.3) -> None:
        self.clock, self.late, self.roster = clock, late, frozenset(roster)
        self.reached: dict[int, float] = {}  # vehicle → when the command reached it
        self.sent: list[tuple[str, int | None]] = []

    @property
    def alive(self) -> set[int]:
        return {0, 1} if self.clock[0] >= self.late else {0}

    def send(self, command: Command, vehicle: int | None = None) -> str:
        self.sent.append(("send", vehicle))
        for vid in self.alive if vehicle is None else {vehicle}:
            self.reached.setdefault(vid, self.clock[0])
        return "c1"

    def repeat(self, cmd_id: str, vehicles: Iterable[int]) -> None:
        assert cmd_id == "c1"
        for vid in vehicles:
            self.sent.append(("repeat", vid))
            self.reached.setdefault(vid, self.clock[0])

    def acknowledged(self, cmd_id: str) -> set[int]:
        return {v for v, at in self.reached.items() if self.clock[0] >= at + STATUS_DELAY}


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    now = [0.0]

    def sleep(s: float) -> None:
        now[0] += s

    monkeypatch.setattr(operator, "time", SimpleNamespace(monotonic=lambda: now[0], sleep=sleep))
    return now


def _run(w: FakeWatcher, vehicle: int | None = None) -> tuple[set[int], set[int]]:
    return operator.send_and_wait(cast(SwarmWatcher, w), Command.START, vehicle, 5.0)


def test_a_vehicle_heard_after_the_send_is_told_again_and_acknowledges(clock: list[float]) -> None:
    w = FakeWatcher(clock, late=operator.SETTLE_S + 0.3)  # heard after the settling
    addressed, acked = _run(w)
    assert addressed == acked == {0, 1}
    assert w.sent == [("send", None), ("repeat", 1)]  # vehicle 0 acknowledged: not told twice
    assert clock[0] < operator.SETTLE_S + REPEAT_S + STATUS_DELAY + 0.2


def test_with_no_roster_the_command_waits_for_the_swarm_to_settle(clock: list[float]) -> None:
    w = FakeWatcher(clock, late=0.3)
    addressed, acked = _run(w)
    assert addressed == acked == {0, 1}
    assert w.sent == [("send", None)]


def test_with_a_roster_the_command_waits_for_every_member(clock: list[float]) -> None:
    w = FakeWatcher(clock, roster=[0, 1])
    addressed, acked = _run(w)
    assert addressed == acked == {0, 1}
    assert w.sent == [("send", None)]  # both were there when it went out


def test_a_roster_member_that_never_appears_delays_the_send_by_half_the_timeout_only(
    clock: list[float],
) -> None:
    w = FakeWatcher(clock, roster=[0, 1, 2])
    addressed, acked = _run(w)
    assert addressed == acked == {0, 1}
    assert w.sent == [("send", None)]
    assert 2.5 <= w.reached[0] < 2.6  # sent when half the 5 s timeout had passed


def test_one_vehicle_addressed_is_told_alone(clock: list[float]) -> None:
    w = FakeWatcher(clock)
    addressed, acked = _run(w, vehicle=1)
    assert addressed == acked == {1}
    assert w.sent == [("send", 1)]
    assert 0 not in w.reached
