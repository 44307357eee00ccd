"""The companion's pure core: state codec, neighbour table, safety filter, state machine."""

from __future__ import annotations

import contextlib
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.bus import codec
from companion.bus.codec import PayloadError, StateMsg, decode, encode
from companion.mission.resume import SafetyResume
from companion.mission.states import SAFETY_RESUME, Command, Inputs, State, next_state
from companion.neighbours import NeighbourTable
from companion.safety import Action, Geofence, OwnState, SafetyConfig, SafetyFilter


def _msg(vehicle: int = 3, seq: int = 1, boot: int = 7, pos=(10.0, -5.0, -20.0), **kw) -> StateMsg:
    base = dict(
        vehicle=vehicle,
        boot=boot,
        seq=seq,
        stamp=12.5,
        pos=pos,
        vel=(1.0, 0.5, 0.0),
        s=42.0,
        speed=1.5,
        waypoint=3,
        phase=1,
        flags=codec.FORMED | codec.ARMED,
    )
    base.update(kw)
    return StateMsg(**base)


def test_codec_round_trip_and_size() -> None:
    m = _msg()
    raw = encode(m)
    assert len(raw) == codec.SIZE == 56
    back = decode(raw, key_vehicle=3)
    assert back.vehicle == 3 and back.seq == 1 and back.formed
    assert back.pos == pytest.approx(m.pos) and back.vel == pytest.approx(m.vel)


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"\x00" * 10, "size"),
        (b"x" * 4096, "oversize"),
        (b"\x01" + encode(_msg())[1:], "version"),
        (encode(_msg(pos=(math.nan, 0.0, 0.0))), "non_finite"),
        (encode(_msg(vel=(500.0, 0.0, 0.0))), "out_of_range"),
        (encode(_msg(pos=(1e6, 0.0, 0.0))), "out_of_range"),
        (encode(_msg(phase=9)), "out_of_range"),
        (encode(_msg(speed=-1.0)), "out_of_range"),
    ],
)
def test_codec_rejects_with_a_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(PayloadError) as err:
        decode(payload, key_vehicle=3)
    assert err.value.reason == reason


def test_codec_rejects_an_id_that_differs_from_the_key() -> None:
    with pytest.raises(PayloadError, match="id_mismatch"):
        decode(encode(_msg(vehicle=4)), key_vehicle=3)


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=80))
def test_codec_never_raises_anything_but_rejected(payload: bytes) -> None:
    with contextlib.suppress(PayloadError):
        decode(payload, key_vehicle=3)


def test_neighbour_table_keeps_newest_refuses_replays_and_drops_stale() -> None:
    now = [0.0]
    table = NeighbourTable(own_id=1, stale_after=1.0, clock=lambda: now[0])
    assert table.admit(_msg(seq=5)) is None
    assert table.admit(_msg(seq=5)) == "replayed"
    assert table.admit(_msg(seq=4)) == "replayed"
    assert table.admit(_msg(seq=1, boot=8)) is None  # restarted: new boot, new sequence
    assert table.admit(_msg(seq=99, boot=7)) == "old_boot"  # a recording of the last boot
    assert table.admit(_msg(vehicle=1)) == "own_echo"
    assert table.counters["replayed"] == 2
    now[0] = 0.5
    (entry,) = table.fresh()
    assert entry.msg.seq == 1 and entry.received == 0.0
    now[0] = 1.6
    assert table.fresh() == [] and table.counters["stale_dropped"] == 1


def _own(alt: float = 20.0, north: float = 0.0, age: float = 0.0) -> OwnState:
    return OwnState(np.array([north, 0.0, -alt]), np.zeros(3), age)


def test_safety_caps_and_non_finite_commands() -> None:
    f = SafetyFilter(SafetyConfig(max_speed_xy=5.0, max_accel=100.0))
    out = f.filter(
        np.array([30.0, 40.0, -9.0]), _own(), np.zeros((0, 3)), np.zeros(0), False, 0.0, 0.05
    )
    assert out.action is Action.FLY
    assert np.hypot(*out.velocity[:2]) == pytest.approx(5.0) and out.velocity[2] == -2.0
    out = f.filter(
        np.array([math.nan, 0.0, 0.0]), _own(), np.zeros((0, 3)), np.zeros(0), False, 0.1, 0.05
    )
    assert not out.velocity.any() and "non-finite command" in out.reasons


def test_safety_stops_then_holds_on_stale_data() -> None:
    f = SafetyFilter(SafetyConfig(hold_after=2.0))
    cmd = np.array([1.0, 0.0, 0.0])
    assert (
        f.filter(cmd, _own(age=1.0), np.zeros((0, 3)), np.zeros(0), False, 10.0, 0.05).action
        is Action.STOP
    )
    assert (
        f.filter(cmd, _own(age=2.0), np.zeros((0, 3)), np.zeros(0), False, 11.9, 0.05).action
        is Action.STOP
    )
    assert (
        f.filter(cmd, _own(age=3.0), np.zeros((0, 3)), np.zeros(0), False, 12.0, 0.05).action
        is Action.HOLD
    )
    # Neighbours expected but none fresh: the same reaction.
    g = SafetyFilter(SafetyConfig())
    out = g.filter(cmd, _own(), np.zeros((0, 3)), np.zeros(0), True, 0.0, 0.05)
    assert out.action is Action.STOP and "no fresh neighbour" in out.reasons
    assert (
        g.filter(cmd, _own(), np.array([[20.0, 0.0, 0.0]]), np.zeros(1), True, 0.1, 0.05).action
        is Action.FLY
    )


def test_safety_separation_override() -> None:
    def closing(lag: float) -> tuple[float, list[str]]:
        f = SafetyFilter(SafetyConfig(safety_distance=3.0, max_accel=100.0, response_lag=lag))
        near = np.array([[3.2, 0.0, 0.0]])
        out = f.filter(np.array([5.0, 0.0, 0.0]), _own(), near, np.zeros(1), True, 0.0, 0.05)
        return float(out.velocity[0]), out.reasons

    instant, reasons = closing(0.0)  # an instant autopilot: half the margin per period
    assert instant == pytest.approx((3.2 - 3.0) / (2 * 0.05)) and "separation" in reasons
    lagging, reasons = closing(0.3)  # the autopilot's lag: slower still (docs/law.md)
    assert 0.0 < lagging < instant / 10 and "separation" in reasons


def test_geofence_altitude_band_and_cylinder() -> None:
    fence = Geofence(min_alt=5.0, max_alt=50.0, centre=(0.0, 0.0), radius=100.0, margin=10.0)
    f = SafetyFilter(SafetyConfig(geofence=fence, max_accel=100.0))
    none = (np.zeros((0, 3)), np.zeros(0), False)
    low = f.filter(np.array([0.0, 0.0, 1.0]), _own(alt=3.0), *none, 0.0, 0.05)
    assert low.velocity[2] < 0  # climbs back into the band
    high = f.filter(np.array([0.0, 0.0, -1.0]), _own(alt=60.0), *none, 0.0, 0.05)
    assert high.velocity[2] > 0
    outside = f.filter(np.array([3.0, 0.0, 0.0]), _own(north=120.0), *none, 0.0, 0.05)
    assert outside.velocity[0] < 0 and "geofence: outside, returning" in outside.reasons
    edge = f.filter(np.array([4.0, 2.0, 0.0]), _own(north=99.0), *none, 0.0, 0.05)
    assert edge.velocity[0] < 4.0 * 0.2 and edge.velocity[1] == pytest.approx(2.0)


def test_geofence_polygon() -> None:
    square = [(0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0)]
    f = SafetyFilter(SafetyConfig(geofence=Geofence(polygon=square), max_accel=100.0))
    own = OwnState(np.array([110.0, 50.0, -20.0]), np.zeros(3), 0.0)
    out = f.filter(np.array([1.0, 0.0, 0.0]), own, np.zeros((0, 3)), np.zeros(0), False, 0.0, 0.05)
    assert out.velocity[0] < 0 and abs(out.velocity[1]) < 1e-9


def _inputs(**kw) -> Inputs:
    base = dict(
        link_up=True,
        autopilot_ready=True,
        armed=False,
        in_air=False,
        altitude_reached=False,
        formed=False,
        arrived=False,
        safety_hold=False,
    )
    base.update(kw)
    return Inputs(**base)


def test_state_machine_happy_path_and_reasons() -> None:
    s = State.CONNECT
    path = []
    for inp in (
        _inputs(),
        _inputs(),
        _inputs(command=Command.START),
        _inputs(armed=True, in_air=True),
        _inputs(armed=True, in_air=True, altitude_reached=True),
        _inputs(armed=True, in_air=True, formed=True),
        _inputs(armed=True, in_air=True, arrived=True),
    ):
        s, why = next_state(s, inp)
        path.append((s, why))
    assert [p[0] for p in path] == [
        State.WAIT_READY,
        State.READY,
        State.CLIMB,
        State.CLIMB,
        State.FORM,
        State.TRANSIT,
        State.ARRIVED,
    ]
    assert path[2][1] == "operator: start"


def test_ready_is_left_when_the_autopilot_is_no_longer_ready_and_start_then_waits() -> None:
    """The readiness gate (pre-arm health, companion-loss parameters set) held only on the way
    into READY: a rebooted autopilot, found while its parameters were set again, would have
    been armed by a 'start' in that window."""
    s, why = next_state(State.READY, _inputs(autopilot_ready=False, command=Command.START))
    assert (s, why) == (State.WAIT_READY, "autopilot no longer ready to arm")
    assert next_state(s, _inputs(autopilot_ready=False, command=Command.START))[0] is s
    assert next_state(s, _inputs())[0] is State.READY
    assert next_state(State.READY, _inputs(auto_start=True, autopilot_ready=False))[0] is s


def test_operator_commands_and_failures_work_in_every_state() -> None:
    for state in State:
        s, _ = next_state(state, _inputs(link_up=False))
        assert s is State.CONNECT
    flying = dict(in_air=True, armed=True)
    for state in (State.CLIMB, State.FORM, State.TRANSIT, State.ARRIVED):
        assert next_state(state, _inputs(command=Command.HOLD, **flying))[0] is State.HOLD
        assert next_state(state, _inputs(safety_hold=True, **flying))[0] is State.HOLD
        assert next_state(state, _inputs(command=Command.LAND, **flying))[0] is State.LAND
        assert next_state(state, _inputs(command=Command.RETURN, **flying))[0] is State.RETURN
    assert next_state(State.LAND, _inputs())[0] is State.LANDED
    assert next_state(State.HOLD, _inputs(command=Command.START, **flying))[0] is State.FORM
    assert next_state(State.WAIT_READY, _inputs(**flying))[0] is State.HOLD


def test_a_vehicle_disarmed_in_flight_is_landed_out_of_the_ring() -> None:
    for state in (State.CLIMB, State.FORM, State.TRANSIT, State.ARRIVED):
        s, why = next_state(state, _inputs(in_air=True, armed=False, disarmed=True))
        assert s is State.LANDED and why is not None and "disarmed in flight" in why
    # Not armed yet (or its report not in yet) is not a disarm.
    assert next_state(State.CLIMB, _inputs(in_air=True, armed=False))[0] is State.CLIMB
    assert next_state(State.HOLD, _inputs(armed=False))[0] is State.LANDED


def test_a_restart_in_the_air_rejoins_a_flying_swarm_and_holds_otherwise() -> None:
    air = dict(in_air=True, armed=True)
    s, why = next_state(State.WAIT_READY, _inputs(swarm_flying=True, **air))
    assert s is State.FORM and why is not None and "rejoin" in why
    assert next_state(State.WAIT_READY, _inputs(swarm_flying=False, **air))[0] is State.HOLD
    # Restarted, its Zenoh links not up yet: it listens first (a netbed soak's restarted
    # companion held 47 ms after its autopilot's first heartbeat, before it heard anyone).
    listen = _inputs(swarm_flying=False, listening=True, **air)
    assert next_state(State.WAIT_READY, listen) == (State.WAIT_READY, None)
    heard = _inputs(swarm_flying=True, listening=True, **air)
    assert next_state(State.WAIT_READY, heard)[0] is State.FORM
    s, why = next_state(State.WAIT_READY, _inputs(lost_link_in_flight=True, **air))
    assert s is State.FORM and why is not None and "link loss" in why


def test_struct_layout_is_documented_size() -> None:
    assert struct.calcsize("<BBHIIdffffffffHBB") == 56


def test_autopilot_taking_over_is_its_own_reason() -> None:
    s, why = next_state(State.FORM, _inputs(autopilot_took_over=True, in_air=True, armed=True))
    assert s is State.HOLD and why is not None and "autopilot left offboard" in why


def test_yaw_is_held_or_along_the_velocity() -> None:
    from companion.autopilot.yaw import yaw_for

    assert yaw_for("hold", 3.0, 3.0) is None
    assert yaw_for("velocity", 0.0, 2.0) == pytest.approx(math.pi / 2)  # east
    assert yaw_for("velocity", 0.1, 0.1) is None  # too slow to say where it is going


def test_mavsdk_urls_from_pymavlink_strings() -> None:
    from companion.autopilot.mavsdk_driver import mavsdk_url

    assert mavsdk_url("udpin:127.0.0.1:14540") == "udpin://127.0.0.1:14540"
    assert mavsdk_url("tcp:10.0.0.2:5760") == "tcpout://10.0.0.2:5760"
    assert mavsdk_url("/dev/ttyACM0,921600") == "serial:///dev/ttyACM0:921600"
    with pytest.raises(ValueError, match="cannot express"):
        mavsdk_url("bogus")


def test_a_cleared_safety_hold_resumes_into_form_only_in_the_air() -> None:
    air = dict(in_air=True, armed=True)
    s, why = next_state(State.HOLD, _inputs(safety_clear=True, **air))
    assert s is State.FORM and why == SAFETY_RESUME
    assert next_state(State.HOLD, _inputs(safety_clear=True))[0] is State.LANDED
    clear_land = _inputs(safety_clear=True, command=Command.LAND, **air)
    assert next_state(State.HOLD, clear_land)[0] is State.LAND  # the operator first


def _ticks(r: SafetyResume, start: float, end: float, trusted: bool = True) -> bool:
    """Call ``due`` every 0.05 s from ``start`` up to ``end`` (a safety hold the autopilot
    keeps for us); the last answer."""
    due, n = False, 0
    while (now := start + 0.05 * n) <= end + 1e-9:
        due, n = r.due(True, True, trusted, now), n + 1
    return due


def test_safety_resume_waits_for_an_unbroken_spell_of_trust() -> None:
    r = SafetyResume(3.0)
    assert not _ticks(r, 10.0, 12.9)
    assert not r.due(True, True, False, 12.95)  # a break: start again
    assert not _ticks(r, 13.0, 15.9)
    assert _ticks(r, 15.95, 16.05)
    assert not r.due(True, False, True, 16.1)  # the autopilot no longer holds for us
    assert not r.due(False, True, True, 16.15)  # not a safety hold
    assert not SafetyResume(None).due(True, True, True, 1e9)


def test_safety_resume_counts_no_trust_across_our_own_stall() -> None:
    """Trusted before a 5 s freeze and in the first tick after is not 3 s of trust: the
    spell starts again at the wake-up, and is due 3 s of ticks later."""
    r = SafetyResume(3.0)
    assert not _ticks(r, 10.0, 11.0)
    assert not r.due(True, True, True, 16.0)  # woken: one look, not a spell
    assert not _ticks(r, 16.05, 18.95)
    assert _ticks(r, 19.0, 19.0)
