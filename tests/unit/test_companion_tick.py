"""The daemon driven tick by tick on fakes: what is decided in a tick is done in that tick."""

from __future__ import annotations

import itertools
import time

from companion.autopilot.interface import FlightMode, LandedState, Request
from companion.bus.interface import Inbox, OperatorCommand
from companion.daemon import Companion
from companion.mission.states import Command, State
from tests.unit.companion_fakes import FakeAutopilot, FakeBus, companion


def _parts(c: Companion) -> tuple[FakeAutopilot, FakeBus]:
    assert isinstance(c.autopilot, FakeAutopilot) and isinstance(c.bus, FakeBus)
    return c.autopilot, c.bus


def _tick(c: Companion, inbox: Inbox | None = None, dt: float = 0.05) -> None:
    ap, bus = _parts(c)
    ap.clock.t += dt
    if ap.telemetry.received < ap.clock.t - dt - 1e-9:  # telemetry keeps arriving
        ap.telemetry.received = ap.clock.t
    if inbox is not None:
        bus.inboxes.append(inbox)
    c.tick()


_ids = itertools.count()


def _command(cmd: Command, alive: frozenset[int], cid: str | None = None) -> Inbox:
    """A fresh operator command (a new id unless given)."""
    cid = cid or f"c{next(_ids)}"
    return Inbox(commands=[OperatorCommand(cmd, cid, time.time() + 10.0)], alive=alive)


def _to_form(c: Companion) -> None:
    """Connect, get ready, start, climb to the formation altitude: the state is FORM."""
    ap, bus = _parts(c)
    _tick(c)
    _tick(c)
    assert c.state is State.READY
    _tick(c, _command(Command.START, bus.alive))
    assert c.state is State.CLIMB
    for _ in range(3):
        _tick(c)
    ap.telemetry.landed = LandedState.IN_AIR
    ap.place(0.0, 0.0, -c.cfg.formation_altitude)
    _tick(c)
    assert c.state is State.FORM


def test_px4_entry_streams_setpoints_then_asks_offboard_then_arms() -> None:
    c = companion()
    ap, bus = _parts(c)
    _tick(c)
    _tick(c)
    _tick(c, _command(Command.START, bus.alive))
    assert c.state is State.CLIMB and ap.requests == []
    _tick(c)
    assert ap.setpoints and ap.setpoints[-1][:2] == (0.0, 0.0)  # proof of life first
    assert ap.setpoints[-1][2] < 0.0  # climbing (NED: up is negative)
    assert ap.requests == [Request.OFFBOARD]
    _tick(c)
    assert ap.requests == [Request.OFFBOARD, Request.ARM]


def test_ardupilot_entry_is_guided_arm_takeoff_without_setpoints() -> None:
    c = companion()
    ap, bus = _parts(c)
    ap.autopilot_type = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    _tick(c)
    _tick(c)
    _tick(c, _command(Command.START, bus.alive))
    for _ in range(4):
        _tick(c)
    assert ap.requests[:3] == [Request.OFFBOARD, Request.ARM, Request.TAKEOFF]
    assert ap.setpoints == []


def test_operator_hold_is_commanded_in_the_tick_that_hears_it() -> None:
    c = companion()
    ap, bus = _parts(c)
    _to_form(c)
    before = len(ap.setpoints)
    _tick(c, _command(Command.HOLD, bus.alive, cid="h7"))
    assert c.state is State.HOLD and ap.requests[-1] is Request.HOLD
    assert len(ap.setpoints) == before  # no setpoint after the hold
    assert c.status().last_command_id == "h7"


def test_a_safety_hold_is_commanded_in_the_tick_that_decides_it() -> None:
    c = companion()
    ap, bus = _parts(c)
    bus.alive = frozenset({0, 1})  # a neighbour is present, but none of its states arrive
    _to_form(c)
    stops = 0
    for _ in range(100):
        n_requests = len(ap.requests)
        _tick(c)
        if c.state is State.HOLD:
            break
        assert ap.setpoints[-1] == (0.0, 0.0, 0.0)  # stale data: stop, not fly on
        stops += 1
    assert c.state is State.HOLD and "safety" in c.reason
    assert ap.requests[n_requests:] == [Request.HOLD]  # in the same tick
    assert stops * 0.05 >= c.cfg.safety.hold_after - 0.1


def test_stale_own_telemetry_stops_the_vehicle() -> None:
    c = companion()
    ap, _ = _parts(c)
    _to_form(c)
    ap.telemetry.received = ap.clock.t - 10.0
    ap.clock.t += 0.05
    c.tick()
    assert ap.setpoints[-1] == (0.0, 0.0, 0.0)


def test_link_loss_reconnects_in_the_same_tick() -> None:
    c = companion()
    ap, _ = _parts(c)
    _to_form(c)
    ap.link_up = False
    opened = ap.opened
    _tick(c)
    assert c.state is State.CONNECT and ap.opened == opened + 1


def test_autopilot_leaving_offboard_ends_in_hold_after_the_grace() -> None:
    c = companion()
    ap, _ = _parts(c)
    _to_form(c)
    _tick(c)  # offboard shown in FORM
    ap.telemetry.mode = FlightMode.MANUAL  # a pilot took it
    n_requests = len(ap.requests)
    for _ in range(100):
        _tick(c)
        if c.state is State.HOLD:
            break
    assert c.state is State.HOLD and "left offboard" in c.reason
    assert ap.requests[n_requests:] == []  # the pilot is never fought: no offboard, no hold


def test_resume_after_hold_asks_for_offboard_again() -> None:
    c = companion()
    ap, bus = _parts(c)
    _to_form(c)
    _tick(c, _command(Command.HOLD, bus.alive))
    assert ap.telemetry.mode is FlightMode.HOLD
    _tick(c, _command(Command.START, bus.alive, cid="s2"))
    assert c.state is State.FORM
    _tick(c)
    assert ap.requests[-1] is Request.OFFBOARD and ap.telemetry.in_offboard


def test_every_tick_publishes_our_state_with_a_rising_sequence() -> None:
    c = companion()
    _, bus = _parts(c)
    for _ in range(5):
        _tick(c)
    seqs = [m.seq for m in bus.states]
    assert seqs == sorted(seqs) and len(set(seqs)) == 5
    assert bus.statuses and bus.statuses[0].vehicle == 0


def test_expired_and_replayed_commands_move_nothing() -> None:
    c = companion()
    _, bus = _parts(c)
    _to_form(c)
    stale = OperatorCommand(Command.HOLD, "old", time.time() - 60.0)
    _tick(c, Inbox(commands=[stale], alive=bus.alive))
    assert c.state is State.FORM and c.counters["reject_command_expired"] == 1
    forever = OperatorCommand(Command.HOLD, "long", time.time() + 3600.0)
    _tick(c, Inbox(commands=[forever], alive=bus.alive))
    assert c.state is State.FORM and c.counters["reject_command_expiry_too_far"] == 1
    hold = OperatorCommand(Command.HOLD, "h1", time.time() + 10.0)
    _tick(c, Inbox(commands=[hold], alive=bus.alive))
    assert c.state is State.HOLD
    _tick(c, _command(Command.START, bus.alive, cid="s1"))
    assert c.state is State.FORM
    _tick(c, Inbox(commands=[hold], alive=bus.alive))  # the same hold, replayed
    assert c.state is State.FORM and c.counters["reject_command_replayed"] == 1
