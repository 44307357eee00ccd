"""Neighbours' states lost on the way: the gaps in each sender's sequence over every sample
the bus drains (not only the one a tick uses), reported in the status, the monitor and the
flight report: how lossy the link is, as the companions saw it."""

from __future__ import annotations

import json
import math
import time
from typing import Any

import pytest

from companion.bus import codec
from companion.bus.codec import ARMED, IN_RING, StateMsg, sender_sequence
from companion.bus.security import ZenohSecurity
from companion.bus.seq_gaps import MAX_GAP, SequenceGaps
from companion.bus.vocabulary import FormatError, Status, SwarmKeys
from companion.bus.zenoh_bus import SwarmBus
from companion.config import ZenohConfig
from swarm_tools.fleet.report import states_missed_share


def _state(vehicle: int, seq: int, boot: int = 7) -> StateMsg:
    return StateMsg(vehicle, boot, seq, 0.0, (6.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0,
                    ARMED | IN_RING)  # fmt: skip


def test_the_sequence_is_read_from_every_version_of_the_payload() -> None:
    msg = _state(3, 123_456, boot=99)
    assert sender_sequence(codec.encode(msg)) == (99, 123_456)
    assert sender_sequence(codec.encode(msg._replace(slot=1.0))) == (99, 123_456)
    assert sender_sequence(b"\x02" * 10) is None


def test_the_gaps_in_a_senders_sequence_are_counted_missed() -> None:
    gaps = SequenceGaps()
    assert gaps.count(1, [(7, 1), (7, 2)]) == (2, 0)
    assert gaps.count(1, [(7, 5), None, (7, 6), (7, 10)]) == (3, 5)  # 3, 4 and 7, 8, 9 lost


def test_a_replay_a_new_boot_and_the_sequences_wrap_are_not_losses() -> None:
    gaps = SequenceGaps()
    assert gaps.count(1, [(7, 0xFFFFFFFE), (7, 0xFFFFFFFF), (7, 0), (7, 1)]) == (4, 0)
    assert gaps.count(1, [(7, 1), (7, 0)]) == (0, 0)  # a repeat, an older one
    assert gaps.count(1, [(9, 400)]) == (1, 0)  # restarted: a sequence of its own
    assert gaps.count(2, [(7, 50)]) == (1, 0)  # a sender's first state: nothing before it


def test_a_wild_jump_counts_at_most_max_gap() -> None:
    gaps = SequenceGaps()
    assert gaps.count(1, [(7, 1), (7, 2_000_000)]) == (2, MAX_GAP)


def test_states_superseded_within_one_drain_arrived_they_were_not_lost() -> None:
    """Reviewer's finding (session 15): counted at the table, the states a tick does not use
    (a sender's older ones in the same drain) were counted lost. A real bus on loopback."""
    bus = SwarmBus(ZenohConfig(security=ZenohSecurity(mode="plain")), "gapbus", 1)
    put, key = bus.session.put, SwarmKeys("gapbus").state(2)
    counted = [0, 0]

    def take_until(heard: int) -> None:
        deadline = time.monotonic() + 5.0
        while counted[0] < heard and time.monotonic() < deadline:
            inbox = bus.take()
            counted[0] += inbox.heard
            counted[1] += inbox.missed
            time.sleep(0.02)

    try:
        put(key, codec.encode(_state(2, 1)))
        take_until(1)
        for seq in (2, 3, 4, 6):  # all arrive between two takes; 5 never does
            put(key, codec.encode(_state(2, seq)))
        time.sleep(0.2)
        take_until(5)
        assert counted == [5, 1]
    finally:
        bus.close()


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


def test_the_counts_travel_in_the_status_and_give_the_reports_share() -> None:
    status = Status(vehicle=3, state="transit", states_heard=900, states_missed=100)
    back = Status.from_json(status.to_json())
    assert (back.states_heard, back.states_missed, back.missed_share) == (900, 100, 0.1)
    final = {"3": back.to_dict(), "4": Status(vehicle=4, state="transit").to_dict()}
    assert states_missed_share(final) == 0.1
    assert math.isnan(states_missed_share({"3": {"ticks": 5}}))  # an older daemon's status
