"""What wakes a companion between its ticks: the sender's surprise flag, the bus's sieve over
raw payloads (flagged, or entering the influence distance), and the daemon aiming it."""

from __future__ import annotations

import numpy as np
import pytest

from companion.autopilot.interface import Telemetry
from companion.bus import codec
from companion.bus.codec import LeadInfo, PayloadError, StateMsg
from companion.mission.states import State
from companion.neighbours import Entry
from companion.publisher import SURPRISE_M, Progress, StatePublisher
from companion.safety import OwnState
from companion.urgency import Sieve, urgency
from tests.unit.test_early_tick import OWN, _flying, _msg

AIM = ((0.0, 0.0, -10.0), 3.0, 2.0)  # own position, influence, vertical clearance


def _raw(north: float, flags: int = codec.IN_RING, down: float = -10.0) -> bytes:
    return codec.encode(
        StateMsg(1, 7, 1, 0.0, (north, 0.0, down), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, flags)
    )


def test_the_surprise_flag_round_trips_and_unknown_flags_are_refused() -> None:
    msg = _msg(1.0)._replace(flags=codec.IN_RING | codec.SURPRISE)
    assert codec.decode(codec.encode(msg), 1).surprise
    assert not codec.decode(codec.encode(_msg(1.0)), 1).surprise
    for bit in (32, 64, 128):
        with pytest.raises(PayloadError) as err:
            codec.decode(codec.encode(msg._replace(flags=bit)), 1)
        assert err.value.reason == "flags"


@pytest.mark.parametrize(
    "extra",
    [
        {},
        {"slot": 0.5},
        {"lead": LeadInfo((1.0, 2.0), (0.0, 0.0), 3, 1, True, 0.1)},
    ],
)
def test_peek_reads_flags_and_position_of_every_version(extra: dict[str, object]) -> None:
    msg = _msg(4.5, 2.25)._replace(flags=codec.FORMED | codec.SURPRISE, **extra)
    assert codec.peek(codec.encode(msg)) == (codec.FORMED | codec.SURPRISE, 4.5, 2.25, -10.0)


@pytest.mark.parametrize("payload", [b"", b"x", bytes(codec.SIZE - 1), bytes(codec.SIZE + 1)])
def test_peek_refuses_what_is_not_a_states_size(payload: bytes) -> None:
    assert codec.peek(payload) is None


def _telemetry(lat: float, vn: float = 0.0) -> Telemetry:
    return Telemetry(received=0.0, lat=lat, lon=8.0, alt=500.0, vel=(vn, 0.0, 0.0))


def test_the_publisher_flags_a_pose_that_departs_from_its_last_prediction() -> None:
    pub = StatePublisher(3, boot=1)
    own = OwnState(np.zeros(3), np.zeros(3), 0.0)
    progress = Progress(0.0, 0.0, 0, 0, False, True)
    first = pub.message(own, _telemetry(47.0), progress, 0.0)
    assert not first.surprise  # nothing published yet: nothing predicted
    pub.sent(_telemetry(47.0, vn=1.0), 0.0)
    on_track = _telemetry(47.0 + 0.05 / 111_319.49, vn=1.0)  # 5 cm in 50 ms at 1 m/s
    assert not pub.message(own, on_track, progress, 0.05).surprise
    jumped = _telemetry(47.0 + (0.05 + 2 * SURPRISE_M) / 111_319.49, vn=1.0)
    assert pub.message(own, jumped, progress, 0.05).surprise
    assert pub.message(own, _telemetry(47.0, vn=2.0), progress, 0.0).surprise  # a velocity step


def test_a_flagged_state_is_urgent_even_where_its_predecessor_predicted_it() -> None:
    prev = _msg(20.0, stamp=1.0)
    on_track = _msg(20.05, stamp=1.05, seq=2)
    assert urgency(on_track, Entry(prev, 1.0), OWN, 6.0, 3.0) is None
    flagged = on_track._replace(flags=on_track.flags | codec.SURPRISE)
    assert urgency(flagged, Entry(prev, 1.0), OWN, 6.0, 3.0) == "departed"


def test_the_sieve_passes_flagged_states_and_only_those_without_an_aim() -> None:
    sieve = Sieve()
    assert sieve.passes("k", _raw(0.0, codec.IN_RING | codec.SURPRISE))
    assert not sieve.passes("k", _raw(0.0))  # on top of us, but no aim: not judged
    sieve.aim(*AIM)
    assert sieve.passes("far", _raw(50.0, codec.SURPRISE))
    assert not sieve.passes("garbage", b"\xff" * 7)


def test_the_sieve_passes_entering_the_influence_distance_once_per_entry() -> None:
    sieve = Sieve()
    sieve.aim(*AIM)
    assert not sieve.passes("a", _raw(5.0))  # outside
    assert sieve.passes("a", _raw(2.0))  # entering
    assert not sieve.passes("a", _raw(1.0))  # staying inside
    assert not sieve.passes("a", _raw(4.0))  # leaving
    assert sieve.passes("a", _raw(2.5))  # entering again
    assert sieve.passes("b", _raw(1.0))  # another key: its own history
    assert not sieve.passes("c", _raw(1.0, down=-13.0))  # above the vertical clearance
    assert not sieve.passes("d", _raw(float("nan")))


def test_the_sieve_remembers_a_bounded_number_of_keys() -> None:
    sieve = Sieve(max_keys=2)
    sieve.aim(*AIM)
    assert sieve.passes("a", _raw(1.0)) and sieve.passes("b", _raw(1.0))
    assert not sieve.passes("a", _raw(1.0))
    assert sieve.passes("c", _raw(1.0)) and sieve.passes("c", _raw(1.0))  # beyond: passes


def test_the_daemon_aims_the_bus_at_its_own_position_in_a_law_state_only() -> None:
    c, ap, bus = _flying()
    assert c.state is State.FORM and bus.aimed is not None
    own, influence, clearance = bus.aimed
    assert own == pytest.approx(c._own_pos)
    law = c.cfg.law
    assert influence == law.safety_distance * law.repulsion_influence
    assert clearance == c.cfg.safety.vertical_clearance
    c.state = State.HOLD
    ap.clock.t += c.dt
    c.tick()
    assert bus.aimed is not None and bus.aimed[0] is None
