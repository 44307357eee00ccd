"""Neighbours' states lost on the way: the gaps in each sender's sequence, counted as the
table takes a state in, reported in the status and the flight report (how lossy the link
is, as the companions saw it)."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from companion.bus.codec import ARMED, IN_RING, StateMsg
from companion.bus.vocabulary import FormatError, Status
from companion.neighbours import MAX_GAP, NeighbourTable
from swarm_tools.fleet.report import states_missed_share


def _state(vehicle: int, seq: int, boot: int = 7) -> StateMsg:
    return StateMsg(vehicle, boot, seq, 0.0, (6.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0,
                    ARMED | IN_RING)  # fmt: skip


def _table() -> NeighbourTable:
    return NeighbourTable(own_id=0, stale_after=1.0, clock=lambda: 100.0)


def test_the_gaps_in_a_senders_sequence_are_counted_missed() -> None:
    table = _table()
    for seq in (1, 2, 5, 6, 10):  # 3, 4 and 7, 8, 9 never came
        assert table.admit(_state(1, seq)) is None
    assert table.counters["accepted"] == 5 and table.counters["missed"] == 5


def test_a_replay_a_new_boot_and_the_sequences_wrap_are_not_losses() -> None:
    table = _table()
    for seq in (0xFFFFFFFE, 0xFFFFFFFF, 0, 1):  # the sequence wraps after 2**32 - 1
        assert table.admit(_state(1, seq)) is None
    assert table.admit(_state(1, 1)) == "replayed"
    assert table.admit(_state(1, 400, boot=9)) is None  # restarted: a sequence of its own
    assert table.admit(_state(2, 50)) is None  # a sender's first state: nothing before it
    assert table.counters["missed"] == 0


def test_a_wild_jump_counts_at_most_max_gap() -> None:
    table = _table()
    table.admit(_state(1, 1))
    table.admit(_state(1, 2_000_000))
    assert table.counters["missed"] == MAX_GAP


def test_the_counts_travel_in_the_status_and_give_the_reports_share() -> None:
    status = Status(vehicle=3, state="transit", states_heard=900, states_missed=100)
    back = Status.from_json(status.to_json())
    assert (back.states_heard, back.states_missed) == (900, 100)
    final = {"3": back.to_dict(), "4": Status(vehicle=4, state="transit").to_dict()}
    assert states_missed_share(final) == 0.1
    assert math.isnan(states_missed_share({"3": {"ticks": 5}}))  # an older daemon's status


@pytest.mark.parametrize(
    "counts",
    [
        {"states_heard": 1 - 10**400, "states_missed": 10**400},  # their share overflowed float
        {"states_missed": -5},
        {"ticks": 2**60},
        {"rejects": {"reject_size": -1}},
    ],
)
def test_a_status_with_negative_or_absurd_counts_is_malformed(counts: dict[str, Any]) -> None:
    """Reviewer's finding (session 15): such a status was accepted, and ``swarm monitor``
    died on its share (OverflowError) or showed -100 %."""
    payload = json.dumps({"vehicle": 3, "state": "transit", **counts}).encode()
    with pytest.raises(FormatError, match="shape"):
        Status.from_json(payload)
