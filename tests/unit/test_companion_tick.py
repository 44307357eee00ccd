"""The daemon driven tick by tick on fakes: what is decided in a tick is done in that tick."""

from __future__ import annotations

import itertools
import math
import time

import pytest

from companion.autopilot.interface import FlightMode, LandedState, Request
from companion.bus.codec import ARMED, IN_RING, StateMsg
from companion.bus.interface import Inbox, OperatorCommand
from companion.config import CompanionConfig
from companion.daemon import Companion
from companion.mission.states import LINK_TAKEN, SAFETY_HOLD, SAFETY_RESUME, Command, State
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


class _FrozenInPoll(FakeAutopilot):
    """A link judged by time, as the drivers judge it; ``freeze`` s pass inside the next poll
    after its drain (SIGSTOP landing there), as a frozen companion sees its clock."""

    freeze: float = 0.0

    @property
    def connected(self) -> bool:
        return self.clock() - self.telemetry.heartbeat_at < 3.0

    def poll(self) -> None:
        super().poll()
        self.clock.t += self.freeze
        self.freeze = 0.0


def test_a_freeze_inside_a_tick_is_a_stall_not_a_lost_link() -> None:
    """Seen in a bed soak: a companion stopped inside a tick, just after its poll, woke to an
    autopilot link that looked lost (heard 5 s ago by its clock) and left transit for
    connect; with no tick gap, no stall was seen. Now the tick gives way to the next one,
    a stall resume, with the link heard afresh."""
    c = companion()
    ap, _ = _parts(c)
    frozen = _FrozenInPoll(ap.clock, ap.origin, ap.telemetry)
    c.autopilot = frozen
    _to_form(c)
    frozen.freeze = 5.0
    _tick(c)
    assert c.state is State.FORM and c.counters["tick_frozen"] == 1
    _tick(c)
    assert c.state is State.FORM and c.counters["stall_resumed"] == 1


def test_a_link_lost_in_flight_resumes_on_its_return_while_the_autopilot_holds() -> None:
    """Every companion of a fleet once lost its link at once (a starved simulator): each went
    to hold on its return, and nothing resumed the swarm. The one that flew resumes."""
    c = companion()
    ap, _ = _parts(c)
    _to_form(c)
    ap.link_up = False
    _tick(c)
    assert c.state is State.CONNECT
    ap.telemetry.mode = FlightMode.HOLD  # its offboard-loss failsafe
    ap.link_up = True
    for _ in range(5):
        _tick(c)
        if c.state is State.FORM:
            break
    assert c.state is State.FORM and "link loss" in c.reason
    _tick(c)
    assert ap.requests[-1] is Request.OFFBOARD


def test_a_link_lost_while_held_or_taken_by_a_pilot_does_not_resume() -> None:
    for held_first, mode in ((True, FlightMode.HOLD), (False, FlightMode.MANUAL)):
        c = companion()
        ap, bus = _parts(c)
        _to_form(c)
        if held_first:
            _tick(c, _command(Command.HOLD, bus.alive))
            assert c.state is State.HOLD
        ap.link_up = False
        _tick(c)
        ap.telemetry.mode = mode
        ap.link_up = True
        for _ in range(5):
            _tick(c)
        why = "already in the air" if held_first else LINK_TAKEN
        assert c.state is State.HOLD and why in c.reason, (held_first, c.reason)


@pytest.mark.parametrize("mode", [FlightMode.LAND, FlightMode.MANUAL, FlightMode.RETURN])
def test_a_link_lost_in_flight_keeps_a_failsafes_or_pilots_mode_while_the_swarm_flies(
    mode: FlightMode,
) -> None:
    """Reviewer's finding (session 15): after a link loss in flight, a neighbour flying the
    ring made the companion rejoin from whatever mode it found: the autopilot's failsafe
    LAND (``on_companion_loss: land``) or a pilot's mode was taken back into the formation."""
    c = companion()
    ap, _ = _parts(c)
    _to_form(c)
    _tick(c)
    ap.link_up = False
    _tick(c)
    assert c.state is State.CONNECT
    ap.telemetry.mode = mode  # its offboard-loss failsafe, or a pilot, while we were cut off
    ap.link_up = True
    n_requests = len(ap.requests)
    for seq in range(1, 11):  # a neighbour flies the ring throughout
        _tick(c, Inbox(states=[_neighbour(seq)], alive=frozenset({0, 1})))
    assert c.state is State.HOLD and c.reason == LINK_TAKEN
    assert ap.requests[n_requests:] == [] and ap.telemetry.mode is mode


def test_after_a_stall_a_failsafe_land_is_kept_when_the_state_was_entered_in_land() -> None:
    """The stall's resume takes "the mode we left it in" as offboard once offboard was shown
    (reviewer's case, session 15: a state entered in LAND by the operator's start)."""
    c = companion()
    ap, bus = _parts(c)
    _to_form(c)
    _tick(c)
    ap.telemetry.mode = FlightMode.LAND  # a pilot's LAND: taken over
    _tick(c)
    assert c.state is State.HOLD
    _tick(c, _command(Command.START, bus.alive))  # the operator resumes it, from LAND
    _tick(c)
    assert c.state is State.FORM and ap.telemetry.in_offboard
    _tick(c)
    n_requests = len(ap.requests)
    ap.telemetry.mode = FlightMode.LAND  # the offboard-loss failsafe, while we were stalled
    _tick(c, dt=1.5)
    _tick(c)
    assert c.state is State.HOLD and ap.requests[n_requests:] == []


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


@pytest.mark.parametrize("autopilot_type", [12, 3])  # PX4, ArduPilot
@pytest.mark.parametrize("mode", [FlightMode.LAND, FlightMode.MANUAL, FlightMode.RETURN])
def test_a_pilot_taking_the_vehicle_mid_climb_is_never_fought(
    autopilot_type: int, mode: FlightMode
) -> None:
    """Found on the simulator: a ground station's AUTO.LAND at 2.7 m of the climb was
    undone within a second (offboard asked again), and the vehicle flew the mission."""
    c = companion()
    ap, bus = _parts(c)
    ap.autopilot_type = autopilot_type
    _tick(c)
    _tick(c)
    _tick(c, _command(Command.START, bus.alive))
    for _ in range(5):
        _tick(c)
    assert c.state is State.CLIMB and ap.telemetry.in_offboard and ap.telemetry.armed
    ap.telemetry.landed = LandedState.IN_AIR
    ap.place(0.0, 0.0, -3.0)
    _tick(c)
    ap.telemetry.mode = mode  # a pilot (or a failsafe) took it
    n_requests, n_setpoints = len(ap.requests), len(ap.setpoints)
    for _ in range(100):  # 5 s
        _tick(c)
    assert c.state is State.HOLD and "left offboard" in c.reason
    assert ap.requests[n_requests:] == []  # no offboard, no arm, no take-off, no hold
    assert len(ap.setpoints) == n_setpoints
    assert ap.telemetry.mode is mode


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


@pytest.mark.parametrize("mode", [FlightMode.MANUAL, FlightMode.LAND, FlightMode.RETURN])
def test_a_pilot_taking_the_vehicle_during_a_resume_is_never_fought(mode: FlightMode) -> None:
    """A resume asks for offboard until the autopilot shows it (3 s at most); a pilot's (or a
    failsafe's) switch in that window, before offboard was shown, was met by up to three
    more offboard requests. A mode we never ask for in a law state is a take-over at once."""
    c = companion()
    ap, bus = _parts(c)
    _to_form(c)
    _tick(c, _command(Command.HOLD, bus.alive))
    assert ap.telemetry.mode is FlightMode.HOLD
    ap.refuse = {Request.OFFBOARD}  # the resume's request not (yet) taken
    _tick(c, _command(Command.START, bus.alive, cid="s2"))
    _tick(c)
    assert c.state is State.FORM and ap.requests[-1] is Request.OFFBOARD
    ap.telemetry.mode = mode
    n_requests = len(ap.requests)
    _tick(c)
    assert c.state is State.HOLD and "left offboard" in c.reason
    for _ in range(80):  # 4 s, past the grace
        _tick(c)
    assert ap.requests[n_requests:] == [] and ap.telemetry.mode is mode


def test_after_a_stall_the_failsafe_hold_is_resumed_and_its_landing_kept() -> None:
    """The autopilot's offboard-loss failsafe acted while we were stalled: its hold is ours
    to resume (as before); its LAND (PX4 ``COM_OBL_RC_ACT``) is not undone."""
    for failsafe, resumed in ((FlightMode.HOLD, True), (FlightMode.LAND, False)):
        c = companion()
        ap, _ = _parts(c)
        _to_form(c)
        _tick(c)
        n_requests = len(ap.requests)
        ap.telemetry.mode = failsafe  # while we were stalled
        _tick(c, dt=1.5)
        assert c.counters["stall_resumed"] == 1
        _tick(c)
        if resumed:
            assert c.state is State.FORM and ap.requests[-1] is Request.OFFBOARD
        else:
            assert c.state is State.HOLD and ap.requests[n_requests:] == []
            assert ap.telemetry.mode is FlightMode.LAND


def test_every_tick_publishes_our_state_with_a_rising_sequence() -> None:
    c = companion(CompanionConfig(publish_every=1))  # the default, auto, is every 2nd at 20 Hz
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


def _neighbour(seq: int, flags: int = ARMED | IN_RING) -> StateMsg:
    """Vehicle 1's state, 6 m north of us at the formation altitude, flying the ring."""
    return StateMsg(1, 7, seq, 0.0, (6.0, 0.0, -10.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, flags)


def _safety_hold(c: Companion) -> None:
    """In FORM with vehicle 1 present but never heard: the safety filter's hold."""
    _, bus = _parts(c)
    bus.alive = frozenset({0, 1})
    _to_form(c)
    for _ in range(100):
        _tick(c)
        if c.state is State.HOLD:
            break
    assert c.state is State.HOLD and c.reason == SAFETY_HOLD


def _hear_neighbour(
    c: Companion, seconds: float, first_seq: int = 1, flags: int = ARMED | IN_RING
) -> float:
    """Tick with vehicle 1's fresh state each tick; the seconds until we left hold (or inf)."""
    _, bus = _parts(c)
    for k in range(round(seconds / 0.05)):
        _tick(c, Inbox(states=[_neighbour(first_seq + k, flags)], alive=bus.alive))
        if c.state is not State.HOLD:
            return (k + 1) * 0.05
    return math.inf


def test_a_safety_hold_resumes_once_fresh_neighbours_were_heard_for_resume_after() -> None:
    c = companion()
    ap, _ = _parts(c)
    _safety_hold(c)
    assert ap.telemetry.mode is FlightMode.HOLD
    for _ in range(40):  # still nobody heard: the hold stays
        _tick(c)
    assert c.state is State.HOLD
    took = _hear_neighbour(c, 10.0)
    after = c.cfg.safety.resume_after
    assert after is not None and after <= took <= after + 0.1
    assert c.state is State.FORM and c.reason == SAFETY_RESUME
    assert c.counters["safety_resumed"] == 1
    n_requests = len(ap.requests)
    _tick(c, Inbox(states=[_neighbour(1000)], alive=frozenset({0, 1})))
    assert ap.requests[n_requests:] == [Request.OFFBOARD] and ap.telemetry.in_offboard


def test_a_swarm_held_all_at_once_resumes_though_nobody_flies_the_ring() -> None:
    # A simulator stall held every vehicle at once; a restarted companion with no autopilot
    # link yet held a presence token but sent no state. Counting only ring members as
    # "heard", nobody ever resumed (the 30-minute netbed soak, minute 5).
    c = companion(CompanionConfig(ring_grace=0.5))
    _, bus = _parts(c)
    _safety_hold(c)
    bus.alive = frozenset({0, 1, 2})  # 2: present, silent
    for k in range(20):  # 1: fresh but holding, out of the ring for longer than ring_grace
        _tick(c, Inbox(states=[_neighbour(1 + k, ARMED)], alive=bus.alive))
    took = _hear_neighbour(c, 10.0, first_seq=100, flags=ARMED)
    after = c.cfg.safety.resume_after
    assert after is not None and took <= after + 0.1  # heard all along: at most the wait
    assert c.state is State.FORM and c.reason == SAFETY_RESUME


def test_a_break_in_the_fresh_data_starts_the_wait_again() -> None:
    c = companion()
    _safety_hold(c)
    assert _hear_neighbour(c, 1.5) == math.inf  # fresh until 2.5 s: short of resume_after
    for _ in range(30):  # 1.5 s without vehicle 1: its state goes stale
        _tick(c)
    assert c.state is State.HOLD
    took = _hear_neighbour(c, 10.0, first_seq=100)  # the full wait, from the new start
    after = c.cfg.safety.resume_after
    assert after is not None and after <= took <= after + 0.1


def test_an_operator_hold_never_resumes_by_itself() -> None:
    c = companion()
    _, bus = _parts(c)
    bus.alive = frozenset({0, 1})
    _to_form(c)
    _tick(c, _command(Command.HOLD, bus.alive))
    assert c.state is State.HOLD
    assert _hear_neighbour(c, 10.0) == math.inf


@pytest.mark.parametrize("mode", [FlightMode.LAND, FlightMode.RETURN, FlightMode.MANUAL])
def test_a_safety_hold_taken_over_by_a_failsafe_or_a_pilot_stays(mode: FlightMode) -> None:
    c = companion()
    ap, _ = _parts(c)
    _safety_hold(c)
    ap.telemetry.mode = mode
    assert _hear_neighbour(c, 10.0) == math.inf
    assert c.counters["safety_resumed"] == 0


def test_resume_after_null_keeps_a_safety_hold_for_the_operator() -> None:
    cfg = CompanionConfig.model_validate({"safety": {"resume_after": None}})
    c = companion(cfg)
    _, bus = _parts(c)
    _safety_hold(c)
    assert _hear_neighbour(c, 10.0) == math.inf
    _tick(c, _command(Command.START, bus.alive))
    assert c.state is State.FORM and c.reason == "operator: start (resume)"


def _restarted_in_the_air() -> Companion:
    c = companion()
    ap, _ = _parts(c)
    ap.telemetry.armed = True
    ap.telemetry.landed = LandedState.IN_AIR
    ap.place(0.0, 0.0, -c.cfg.formation_altitude)
    _tick(c)
    assert c.state is State.WAIT_READY
    return c


def test_a_restart_in_the_air_listens_for_the_swarm_before_it_holds() -> None:
    c = _restarted_in_the_air()
    listen = c.cfg.rejoin_listen
    for _ in range(round(0.9 * listen / 0.05)):  # nobody heard yet: its links may be coming up
        _tick(c)
    assert c.state is State.WAIT_READY
    for _ in range(round(0.2 * listen / 0.05)):
        _tick(c)
    assert c.state is State.HOLD and "already in the air" in c.reason
    c = _restarted_in_the_air()
    for _ in range(round(0.5 * listen / 0.05)):
        _tick(c)
    _tick(c, Inbox(states=[_neighbour(1)], alive=frozenset({0, 1})))  # heard within the window
    assert c.state is State.FORM and "rejoining" in c.reason


def test_auto_start_takes_off_once_not_again_after_the_autopilot_restarts_on_the_ground() -> None:
    """A simulator SIGKILLed and restarted under a flying swarm (session 12): each autopilot
    came back on the ground, disarmed, ready to arm; one companion, with ``auto_start``, took
    off again by itself and flew the mission alone while the others landed."""
    c = companion(CompanionConfig(auto_start=True))
    ap, _ = _parts(c)
    for _ in range(3):
        _tick(c)
    assert c.state is State.CLIMB and c.reason == "auto start"  # the first take-off
    ap.telemetry.landed = LandedState.IN_AIR
    ap.place(0.0, 0.0, -c.cfg.formation_altitude)
    _tick(c)
    assert c.state is State.FORM
    ap.link_up = False
    _tick(c)
    assert c.state is State.CONNECT
    ap.telemetry.landed = LandedState.ON_GROUND  # a fresh autopilot on the ground
    ap.telemetry.armed = False
    ap.place(0.0, 0.0, 0.0)
    ap.link_up = True
    for _ in range(20):
        _tick(c)
    assert c.state is State.READY, (c.state, c.reason)  # waits for the operator's start
