"""``publish_every``: our state every N-th tick, and at once when it matters (a surprise, a
neighbour's influence distance entered, a new phase, waypoint or flag); the sequence counts
the states sent, without gaps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from companion.autopilot.interface import Telemetry
from companion.bus import codec
from companion.config import CompanionConfig
from companion.publisher import Progress, StatePublisher
from companion.safety import OwnState
from swarm_tools.fleet.report import host_warning, states_per_tick
from tests.unit.companion_fakes import FakeBus, companion
from tests.unit.test_companion_tick import _tick

OWN = OwnState(np.zeros(3), np.zeros(3), 0.0)
STEADY = Telemetry(received=0.0, lat=47.0, lon=8.0, alt=500.0, vel=(0.0, 0.0, 0.0))


def _offered(pub: StatePublisher, every: int, ticks: int, progress: Progress) -> list[int]:
    """Offer a steady state each tick; the sequence numbers of those sent."""
    sent = []
    for k in range(ticks):
        msg = pub.message(OWN, STEADY, progress, 0.05 * k)
        if pub.due(msg, False, every):
            pub.sent(STEADY, 0.05 * k, msg)
            sent.append(msg.seq)
    return sent


def test_every_tick_by_default_and_every_nth_when_asked_with_no_gap_in_the_sequence() -> None:
    still = Progress(0.0, 0.0, 0, 1, False, True)
    assert _offered(StatePublisher(3, boot=1), 1, 6, still) == [1, 2, 3, 4, 5, 6]
    pub = StatePublisher(3, boot=1)
    assert _offered(pub, 3, 7, still) == [1, 2, 3]  # ticks 0, 3 and 6
    assert pub.seq == 3


def test_an_urgent_state_or_a_new_phase_waypoint_or_flag_goes_out_at_once() -> None:
    pub = StatePublisher(3, boot=1)
    still = Progress(0.0, 0.0, 0, 1, False, True)
    first = pub.message(OWN, STEADY, still, 0.0)
    assert pub.due(first, False, 5)
    pub.sent(STEADY, 0.0, first)
    held = pub.message(OWN, STEADY, still, 0.05)
    assert not pub.due(held, False, 5)
    assert pub.due(held, True, 5)  # urgent
    for changed in (
        still._replace(phase=2),
        still._replace(waypoint=1),
        still._replace(formed=True),
    ):
        assert pub.due(pub.message(OWN, STEADY, changed, 0.05), False, 5), changed
    surprised = held._replace(flags=held.flags | codec.SURPRISE)
    assert not pub.due(surprised, False, 5)  # the flag alone: urgent says it (the daemon)


def test_with_repeat_the_message_after_an_urgent_or_changed_one_goes_out_too() -> None:
    pub = StatePublisher(3, boot=1)
    still = Progress(0.0, 0.0, 0, 1, False, True)
    sent = []
    for k in range(12):
        progress = still._replace(phase=2) if k >= 6 else still
        msg = pub.message(OWN, STEADY, progress, 0.05 * k)
        if pub.due(msg, k == 3, 5, repeat=True):
            pub.sent(STEADY, 0.05 * k, msg)
            sent.append(k)
    # the first (0) and its repeat, urgent (3) and its repeat, the new phase (6) and its
    # repeat, then every 5th from the repeat (12 is past the end)
    assert sent == [0, 1, 3, 4, 6, 7]
    pub = StatePublisher(3, boot=1)
    assert _offered(pub, 5, 7, still) == [1, 2]  # ticks 0 and 5: no repeat unless asked


def _published(every: int, ticks: int, repeat: bool = False) -> FakeBus:
    c = companion(CompanionConfig(publish_every=every, publish_repeat=repeat))
    for _ in range(ticks):
        _tick(c)
    assert isinstance(c.bus, FakeBus)
    return c.bus


def test_the_daemon_repeats_its_first_state_with_publish_repeat_and_not_without() -> None:
    """A steady vehicle on the ground: only its first state is a change (nothing sent yet)."""
    plain, repeated = _published(3, 30), _published(3, 30, repeat=True)
    assert len(plain.states) == 10  # ticks 0, 3, …, 27
    assert len(repeated.states) == 11  # ticks 0, 1 (the repeat), 4, …, 28
    assert [m.seq for m in repeated.states] == list(range(1, 12))


def test_the_daemon_publishes_every_nth_tick_of_a_steady_vehicle() -> None:
    every_tick, third = _published(1, 30), _published(3, 30)
    assert len(every_tick.states) == 30
    assert 10 <= len(third.states) <= 12  # every third, and each change of state at once
    assert [m.seq for m in third.states] == list(range(1, len(third.states) + 1))


def test_the_status_counts_the_states_sent_not_the_ticks() -> None:
    for every in (1, 3):
        c = companion(CompanionConfig(publish_every=every))
        for _ in range(30):
            _tick(c)
        assert isinstance(c.bus, FakeBus)
        assert c.status().states_sent == len(c.bus.states) == (30 if every == 1 else 10)


def test_states_too_far_apart_for_stale_after_are_a_config_error() -> None:
    """States must outlast two lost in a row: 3 · N · period ≤ stale_after (1 s)."""
    CompanionConfig(publish_every=6, rate_hz=20.0)  # 0.3 s apart: three of them in 0.9 s
    CompanionConfig(publish_every=3, rate_hz=10.0)
    with pytest.raises(ValidationError, match="publish_every 7 at 20 Hz"):
        CompanionConfig(publish_every=7, rate_hz=20.0)
    # 0.4 s apart passed the old rule (half of stale_after) and never formed offline under
    # 20 % loss (docs/benchmarks/formation_quality_publish_every.md).
    with pytest.raises(ValidationError, match="2 lost in a row"):
        CompanionConfig(publish_every=4, rate_hz=10.0)
    CompanionConfig(publish_every=4, rate_hz=10.0, stale_after=1.25)


def test_a_flight_report_gives_the_states_sent_per_tick_from_the_last_statuses() -> None:
    final = {"0": {"ticks": 100, "states_sent": 50}, "1": {"ticks": 100, "states_sent": 56}}
    assert states_per_tick(final) == 0.53
    assert math.isnan(states_per_tick({"0": {"ticks": 100}}))  # a daemon too old to count
    assert math.isnan(states_per_tick({}))


def test_a_flight_report_warns_when_the_host_did_not_keep_the_loops_in_time() -> None:
    assert host_warning({"loop_overruns": 10, "loop_ticks": 1000}) is None  # 1 %: in time
    warning = host_warning({"loop_overruns": 2065, "loop_ticks": 15959})
    assert warning is not None and "12.9%" in warning
    assert host_warning({"loop_overruns": 0, "loop_ticks": 0}) is None
