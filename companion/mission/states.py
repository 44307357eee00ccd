"""The daemon's mission state machine, pure: (state, inputs) → (state, reason).

connect → wait until ready → arm and climb to the formation altitude → form the circle
around the first path point → transit along the path → arrived → hold or land, as
configured. Operator commands (start, hold, land, return) work in every state; a lost
autopilot link goes back to connect; untrustworthy data ends in hold; a vehicle disarmed
in flight is landed (out of the ring); a restarted daemon whose vehicle is in the air
rejoins a flying swarm (heard within ``rejoin_listen`` s), and holds otherwise; a safety
hold resumes by itself once its cause is gone (:mod:`companion.mission.resume` decides
when).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

SAFETY_HOLD = "safety: data not trustworthy"
LINK_RESUME = "in the air after a link loss, held for us: resuming"
LINK_TAKEN = "in the air after a link loss, taken by its failsafe or a pilot: kept"
SAFETY_RESUME = "safety: data trustworthy again (resume)"


class State(Enum):
    CONNECT = "connect"
    WAIT_READY = "wait_ready"
    READY = "ready"  # waiting for the operator's start (or starting at once if configured)
    CLIMB = "climb"
    FORM = "form"
    TRANSIT = "transit"
    ARRIVED = "arrived"
    HOLD = "hold"
    LAND = "land"
    RETURN = "return"
    LANDED = "landed"


class Command(Enum):
    START = "start"
    HOLD = "hold"
    LAND = "land"
    RETURN = "return"
    CLEAR = "clear"  # forget the silent vehicles kept as obstacles (the state is unchanged)


@dataclass(frozen=True)
class Inputs:
    """What one tick knows."""

    link_up: bool
    autopilot_ready: bool
    armed: bool
    in_air: bool
    altitude_reached: bool
    formed: bool  # the law says the neighbourhood is formed (and transit began)
    arrived: bool  # progress reached the path's end
    safety_hold: bool  # the safety filter asks for the autopilot's hold
    safety_clear: bool = False  # a safety hold's cause has been gone long enough to resume
    autopilot_took_over: bool = False  # it left offboard by itself (its own failsafe or a
    # pilot); in wait_ready, its mode after a link loss of ours in flight is not one we ask for
    swarm_flying: bool = False  # a neighbour flies the formation (a restart may rejoin it)
    listening: bool = False  # a fresh process, in the air: still listening for a flying swarm
    lost_link_in_flight: bool = False  # this process flew it when the link went, and the
    # autopilot holds it for us since (its offboard-loss hold): the link's return resumes
    disarmed: bool = False  # armed at the last report, not now (not "not armed yet")
    command: Command | None = None
    auto_start: bool = False
    land_on_arrival: bool = False


FLYING = frozenset({State.CLIMB, State.FORM, State.TRANSIT, State.ARRIVED})
"""The states in which the daemon streams setpoints (and the safety filter acts)."""


def next_state(state: State, i: Inputs) -> tuple[State, str | None]:
    """The next state and why it changed (None when it did not)."""
    if not i.link_up and state is not State.CONNECT:
        return State.CONNECT, "autopilot link lost"
    if i.command is Command.LAND and state not in (State.LAND, State.LANDED, State.CONNECT):
        return State.LAND, "operator: land"
    if i.command is Command.RETURN and state not in (State.RETURN, State.LANDED, State.CONNECT):
        return State.RETURN, "operator: return"
    if i.command is Command.HOLD and state in FLYING:
        return State.HOLD, "operator: hold"
    if state in FLYING and i.disarmed:
        return State.LANDED, "disarmed in flight (by the autopilot, a pilot or a crash)"
    if i.autopilot_took_over and state in FLYING:
        return State.HOLD, "autopilot left offboard (its own failsafe or a pilot)"
    if i.safety_hold and state in FLYING:
        return State.HOLD, SAFETY_HOLD
    if state is State.CONNECT:
        return (State.WAIT_READY, "autopilot heartbeat") if i.link_up else (state, None)
    if state is State.WAIT_READY:
        if i.in_air and i.autopilot_took_over:  # while the link was lost: never fought
            return State.HOLD, LINK_TAKEN
        if i.in_air and i.armed and i.swarm_flying:
            return State.FORM, "in the air on connect: rejoining the swarm"
        if i.in_air and i.armed and i.lost_link_in_flight:
            return State.FORM, LINK_RESUME
        if i.in_air and i.listening:  # its links may not be up yet: give them time
            return state, None
        if i.in_air:
            return State.HOLD, "already in the air on connect"
        return (State.READY, "autopilot ready to arm") if i.autopilot_ready else (state, None)
    if state is State.READY:
        if not i.autopilot_ready:  # a reboot, a parameter changed, a fix lost: not armed so
            return State.WAIT_READY, "autopilot no longer ready to arm"
        if i.command is Command.START or i.auto_start:
            return State.CLIMB, "operator: start" if i.command is Command.START else "auto start"
        return state, None
    if state is State.CLIMB:
        return (State.FORM, "formation altitude reached") if i.altitude_reached else (state, None)
    if state is State.FORM:
        return (State.TRANSIT, "neighbourhood formed") if i.formed else (state, None)
    if state is State.TRANSIT:
        return (State.ARRIVED, "end of the path") if i.arrived else (state, None)
    if state is State.ARRIVED and i.land_on_arrival:
        return State.LAND, "arrived: landing as configured"
    if state is State.HOLD and i.command is Command.START and i.in_air:
        return State.FORM, "operator: start (resume)"
    if state is State.HOLD and i.safety_clear and i.in_air and i.armed:
        return State.FORM, SAFETY_RESUME
    if state in (State.HOLD, State.LAND, State.RETURN) and not i.in_air and not i.armed:
        return State.LANDED, "on the ground, disarmed"
    return state, None
