"""What wakes a companion between its ticks: its neighbour sends a state as urgent (on its
urgent key too) when it is a surprise (flagged) or enters another's influence distance."""

from __future__ import annotations

import numpy as np
import pytest

from companion.autopilot.interface import Telemetry
from companion.bus import codec
from companion.bus.codec import PayloadError, StateMsg
from companion.config import CompanionConfig
from companion.neighbours import Entry
from companion.publisher import SURPRISE_M, Progress, StatePublisher
from companion.safety import OwnState
from companion.urgency import entering, urgency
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


def test_entering_a_neighbours_influence_distance_is_urgent_once_per_entry() -> None:
    around = [(1, (5.0, 0.0, -10.0)), (2, (0.0, 9.0, -10.0)), (3, (1.0, 0.0, -14.0))]
    near, entered = entering((0.0, 0.0, -10.0), around, frozenset(), 3.0, 2.0)
    assert near == frozenset() and not entered  # 3 is above the vertical clearance
    near, entered = entering((3.0, 0.0, -10.0), around, near, 3.0, 2.0)
    assert near == {1} and entered
    near, entered = entering((3.5, 0.0, -10.0), around, near, 3.0, 2.0)
    assert near == {1} and not entered  # still within: followed by the periodic ticks
    near, entered = entering((1.0, 7.0, -10.0), around, near, 3.0, 2.0)
    assert near == {2} and entered  # left 1, entered 2
    near, entered = entering((9.0, 9.0, -10.0), around, near, 3.0, 2.0)
    assert near == frozenset() and not entered  # leaving is not urgent
    assert entering((float("nan"), 0.0, -10.0), around, near, 3.0, 2.0) == (frozenset(), False)


def test_the_daemon_publishes_as_urgent_a_surprise_and_an_entry_only() -> None:
    # Vehicle 1 at 20 m north of us, at our altitude; every state offered goes out unless
    # held by publish_every (auto would hold every other one of a steady flight).
    c, ap, bus = _flying(vehicle_at=20.0, cfg=CompanionConfig(publish_every=1))
    assert bus.states and not bus.urgent  # flying as predicted, far from anyone
    ap.clock.t += 0.01
    ap.place(0.0, 0.0, -c.cfg.formation_altitude, vel=(2.0, 0.0, 0.0))  # a velocity step
    c._publish(_own(c), ap.clock.t)
    assert bus.urgent == [bus.states[-1]] and bus.states[-1].surprise
    law = c.cfg.law
    influence = law.safety_distance * law.repulsion_influence
    alt = -c.cfg.formation_altitude
    north = 20.0 - influence - 0.05
    for k, urgent in enumerate([True, True, False]):  # a jump; then as predicted, entering
        ap.clock.t += 0.05
        ap.place(north + 0.1 * k, 0.0, alt, vel=(2.0, 0.0, 0.0))
        c._publish(_own(c), ap.clock.t)
        assert (bus.urgent[-1:] == bus.states[-1:]) is urgent, k
        assert bus.states[-1].surprise is (k == 0), k  # only the jump surprises


def _own(c: object) -> OwnState:
    from companion.observe import own_state

    ap = c.autopilot  # type: ignore[attr-defined]
    own = own_state(ap.telemetry, c.origin, ap.clock.t)  # type: ignore[attr-defined]
    assert own is not None
    return own
