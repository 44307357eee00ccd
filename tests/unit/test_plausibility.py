"""Neighbour states that break physics or the mission are refused or stripped (the attacks
of the security issue, replayed against the neighbour table)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.bus.codec import FORMED, StateMsg
from companion.mission.path import Path
from companion.mission.progress import Phase
from companion.neighbours import NeighbourTable
from companion.plausibility import Limits, serial_newer

PATH = Path(np.array([[15.0, 15.0], [165.0, 15.0]]))
LIMITS = Limits(
    v_max=5.0, vehicle_speed=15.0, transit_speed=3.0, radius=20.0, path=PATH, area_margin=300.0
)


class Clock:
    t = 50.0

    def __call__(self) -> float:
        return self.t


def _msg(seq: int = 1, boot: int = 1000, pos=(15.0, -5.0, -10.0), **kw) -> StateMsg:
    fields = dict(vehicle=3, boot=boot, seq=seq, stamp=10.0 + 0.05 * seq, pos=pos,
                  vel=(0.0, 0.0, 0.0), s=0.0, speed=0.0, waypoint=0, phase=int(Phase.FORM),
                  flags=0)  # fmt: skip
    fields.update(kw)
    return StateMsg(**fields)


def _table() -> tuple[NeighbourTable, Clock]:
    clock = Clock()
    return NeighbourTable(0, 1.0, clock, LIMITS), clock


def test_serial_numbers_wrap() -> None:
    assert serial_newer(1, 0) and serial_newer(0, 0xFFFFFFFF) and not serial_newer(5, 5)
    assert not serial_newer(0xFFFFFFF0, 3)


def test_a_vehicle_far_outside_the_operating_area_is_refused() -> None:
    table, _ = _table()
    assert table.admit(_msg(pos=(2800.0, 0.0, -10.0))) == "outside_area"
    assert table.fresh() == []


def test_faster_than_a_vehicle_flies_is_refused() -> None:
    table, _ = _table()
    assert table.admit(_msg(vel=(30.0, 0.0, 0.0))) == "too_fast"


def test_a_position_jump_is_refused_and_the_vehicle_recovers_once_stale() -> None:
    table, clock = _table()
    assert table.admit(_msg(seq=1)) is None
    clock.t += 0.05
    assert table.admit(_msg(seq=2, pos=(60.0, -5.0, -10.0))) == "position_jump"
    clock.t += 0.05
    assert table.admit(_msg(seq=3, pos=(15.2, -5.0, -10.0))) is None  # the true track
    clock.t += 2.0  # silent past stale_after: forgotten, then heard afresh
    table.fresh()
    assert table.admit(_msg(seq=50, pos=(40.0, -5.0, -10.0))) is None


def test_a_sequence_jump_cannot_lock_out_the_real_sender() -> None:
    table, clock = _table()
    assert table.admit(_msg(seq=10)) is None
    clock.t += 0.05
    assert table.admit(_msg(seq=10 + 10**6)) == "sequence_jump"
    clock.t += 0.05
    assert table.admit(_msg(seq=11)) is None  # the real vehicle's next state still counts


def test_sequence_wrap_is_an_advance() -> None:
    table, clock = _table()
    assert table.admit(_msg(seq=0xFFFFFFFF)) is None
    clock.t += 0.05
    assert table.admit(_msg(seq=0, stamp=10.0 + 0.05 * 0x100000000)) is None


def test_a_recording_of_an_earlier_boot_is_refused_even_after_staleness() -> None:
    table, clock = _table()
    assert table.admit(_msg(boot=1000, seq=500)) is None
    clock.t += 0.05
    assert table.admit(_msg(boot=1010, seq=1)) is None  # restarted
    clock.t += 5.0
    table.fresh()  # the entry went stale and was dropped
    assert table.admit(_msg(boot=1000, seq=900)) == "old_boot"


@pytest.mark.parametrize(
    ("claim", "reason"),
    [
        (dict(s=1e7, phase=int(Phase.TRANSIT)), "beyond_path"),
        (dict(speed=25.0, phase=int(Phase.TRANSIT)), "centre_too_fast"),
        (dict(s=100.0, phase=int(Phase.TRANSIT)), "off_its_circle"),  # far from point(100)
    ],
)
def test_impossible_progress_is_stripped_but_the_vehicle_stays_visible(
    claim: dict, reason: str
) -> None:
    table, _ = _table()
    assert table.admit(_msg(flags=FORMED, **claim)) is None
    assert table.counters[f"distrusted_{reason}"] == 1
    (entry,) = table.fresh()
    assert entry.msg.pos == (15.0, -5.0, -10.0)  # the separation guard still sees it
    assert entry.msg.phase == Phase.FORM and entry.msg.s == 0.0 and not entry.msg.formed


def test_progress_faster_than_the_centre_can_move_is_stripped() -> None:
    table, clock = _table()
    both = (45.0, 15.0 + 300**0.5, -10.0)  # on the circles around point(20) and point(40)
    assert table.admit(_msg(seq=1, s=20.0, phase=int(Phase.TRANSIT), pos=both)) is None
    clock.t += 0.05
    assert table.admit(_msg(seq=2, s=40.0, speed=3.0, phase=int(Phase.TRANSIT), pos=both)) is None
    assert table.counters["distrusted_progress_jump"] == 1  # 20 m of arc in 50 ms


def test_silent_vehicles_become_bounded_ghosts_until_heard_again() -> None:
    from companion.ghosts import MAX_GHOSTS

    table, clock = _table()
    for vid in range(MAX_GHOSTS + 10):
        table.admit(_msg(vehicle=vid + 1))
    clock.t += 2.0
    assert table.fresh() == [] and len(table.ghosts) == MAX_GHOSTS
    assert table.admit(_msg(vehicle=MAX_GHOSTS + 10, seq=2, stamp=20.0)) is None
    assert MAX_GHOSTS + 10 not in table.ghosts.ids()  # heard again: a neighbour, not a ghost


def test_a_silent_ring_member_keeps_its_slot_for_a_while() -> None:
    """A partition: vehicles 3 and 4 fall silent (and leave the presence set). The one that
    flew the formation still counts in the ring for keep_slot s, so we do not re-space into
    its place; one that was holding does not count."""
    from companion.bus.codec import IN_RING
    from companion.config import CompanionConfig
    from companion.safety import OwnState
    from companion.surroundings import surroundings

    table, clock = _table()
    table.admit(_msg(vehicle=3, flags=IN_RING))
    table.admit(_msg(vehicle=4, pos=(-15.0, 5.0, -10.0)))  # holding: not in the ring
    cfg = CompanionConfig()
    own = OwnState(np.array([0.0, 0.0, -10.0]), np.zeros(3), 0.0)
    clock.t += 2.0
    table.fresh()  # both stale: ghosts now
    around = surroundings(table, frozenset({0}), own, 0, cfg, clock.t)
    assert around.n_live == 2 and sorted(around.obstacle_ids) == [3, 4]
    clock.t += cfg.silent_vehicles.keep_slot
    around = surroundings(table, frozenset({0}), own, 0, cfg, clock.t)
    assert around.n_live == 1  # given up: the ring re-spaces without it


def test_fresh_in_ring_states_make_a_member_even_when_its_token_was_missed() -> None:
    """After a freeze the tokens of two companions were lost with their links while their
    states flowed again: each stayed an obstacle to the other for good. Fresh states are
    presence too; a token alone (no state yet) still counts in the ring."""
    from companion.bus.codec import IN_RING
    from companion.config import CompanionConfig
    from companion.safety import OwnState
    from companion.surroundings import surroundings

    table, clock = _table()
    table.admit(_msg(vehicle=3, flags=IN_RING))
    cfg = CompanionConfig()
    own = OwnState(np.array([0.0, 0.0, -10.0]), np.zeros(3), 0.0)
    around = surroundings(table, frozenset({0}), own, 0, cfg, clock.t)  # no token of 3
    assert [e.msg.vehicle for e in around.members] == [3] and around.obstacle_ids == []
    assert around.n_live == 2
    around = surroundings(table, frozenset({0, 3, 5}), own, 0, cfg, clock.t)
    assert around.n_live == 3  # 5: present, not heard yet
