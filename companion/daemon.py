"""The companion daemon: one vehicle's timed loop, each tick one straight line.

    observe  telemetry from the autopilot, a decoded inbox from the bus
    decide   the flight step (law, progress, altitude), the safety filter and the state
             machine, together: what is decided in a tick is acted on in that tick
    act      requests to the autopilot and the setpoint
    publish  our state (and, twice a second, our status)
    record   one tick record

Between two periodic ticks the daemon sleeps in ``select`` on the autopilot link and on the
bus's wake-up descriptor (readable only once a state has arrived), and on that only while
an early tick could still run (:func:`companion.urgency.watch_window`): a neighbour state
that departs from its prediction or comes within the separation influence distance runs
one early tick, on its true elapsed time (:mod:`companion.urgency` bounds them: at most one
per period).

The autopilot, the bus and the clock are passed in (:mod:`companion.runtime` builds the
real ones), so a test can run one tick at a time with fakes. No maths lives here: it is in
``companion.law``, ``companion.mission`` and ``companion.safety``.
"""

from __future__ import annotations

import logging
import math
import select
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.actuator import Actuator
from companion.autopilot.interface import Autopilot, FlightMode, Request
from companion.bus.codec import ARMED, StateMsg
from companion.bus.interface import Bus, Inbox, OperatorCommand
from companion.bus.link_watch import LinkWatch
from companion.bus.vocabulary import Status
from companion.config import CompanionConfig
from companion.fd_watch import FdWatch
from companion.flight import (
    flight_step,
    heard_from,
    lead_info,
    progress_held,
    role_of,
    slot_info,
)
from companion.mission.avoidance import obstacle_plan, with_map
from companion.mission.climb import climb_hold
from companion.mission.leader import LeadMemory
from companion.mission.path import Path
from companion.mission.progress import Phase
from companion.mission.resume import SafetyResume
from companion.mission.sensing import Sensed
from companion.mission.states import (
    FLYING,
    SAFETY_HOLD,
    SAFETY_RESUME,
    Command,
    Inputs,
    State,
    next_state,
)
from companion.mission.vehicle_step import Memory, altitude_hold
from companion.neighbours import NeighbourTable
from companion.observe import CommandGate, in_air, own_state, take_in
from companion.plausibility import Limits
from companion.publish_rule import spacing_warning
from companion.publisher import Progress, StatePublisher, autopilot_status
from companion.safety import Action, OwnState, SafetyFilter, untrusted_because
from companion.sensed_share import SensedShare
from companion.surroundings import Surroundings, surroundings
from companion.tick_log import TickLog, TickRecord
from companion.urgency import early_tick_at, entering, next_look, urgency, watch_window
from companion.wallclock import wall_clock
from companion.warmup import warm_up
from swarm_common.gc_tuning import freeze_after_start
from swarm_common.geodesy import GeoPoint, NedFrame

log = logging.getLogger("companion")

OFFBOARD_GRACE = 3.0  # s for the autopilot to show offboard (1 Hz heartbeat, a retry)
STATUS_PERIOD = 0.5  # s between status messages
STALLED_AFTER = 1.0  # s between two ticks that means the daemon itself was frozen
TWIN_HOLD = 5.0  # s a second daemon under our id keeps us held after it was last heard
TWIN_REASON = "another companion under our vehicle id"
MIN_STEP = 1e-3  # s: the shortest elapsed time a tick integrates over
WAKE_MERGE = 1e-3  # s: a look due this soon after a wake-up is taken in it (one wake-up)
_LAW_STATES = FLYING - {State.CLIMB}
_HOLDING_FOR_US = frozenset({FlightMode.HOLD, FlightMode.OFFBOARD})  # nobody else took it


@dataclass
class Plan:
    """What the flight step and the safety filter want this tick."""

    velocity: list[float] | None = None  # the setpoint to send (None: send none)
    request: Request | None = None  # an entry request (climbing into offboard flight)
    value: float = math.nan  # its parameter (the take-off height)
    action: Action = Action.FLY
    cmd_law: list[float] | None = None
    reasons: list[str] = field(default_factory=list)
    used: list[int] = field(default_factory=list)


def neighbour_limits(cfg: CompanionConfig, path: Path) -> Limits:
    """What the mission allows a neighbour's state to claim."""
    c = cfg.neighbour_checks
    return Limits(
        v_max=cfg.law.v_max, vehicle_speed=c.vehicle_speed,
        transit_speed=cfg.mission.transit_speed, radius=cfg.law.radius, path=path,
        area_margin=c.area_margin, speed_factor=c.speed_factor, jump_margin=c.jump_margin,
        arc_margin=c.arc_margin, ring_margin=c.ring_margin,
    )  # fmt: skip


def _deaf(around: Surroundings) -> bool:
    """Others are there (ring members, heard or not) but no fresh state of anyone is: our
    picture of the swarm cannot be trusted. Any fresh state counts, a member's or not: when
    every vehicle held at once (a simulator stall), none was a member and none resumed."""
    return around.n_live > 1 and around.heard == 0


class Companion:
    """One vehicle's daemon. ``run(stop)`` until the event is set, then leave it holding."""

    def __init__(
        self,
        cfg: CompanionConfig,
        vehicle: int,
        autopilot: Autopilot,
        bus: Bus,
        clock: Callable[[], float] = time.monotonic,
        tick_log: TickLog | None = None,
        wall_clock: Callable[[], float] = wall_clock,
        gate: CommandGate | None = None,  # the operator's commands (default: in memory only)
    ) -> None:
        self.cfg = cfg
        self.vehicle = vehicle
        self.autopilot = autopilot
        self.bus = bus
        self.clock = clock
        self.dt = 1.0 / cfg.rate_hz
        self.name = f"vehicle {vehicle}"
        self.counters: Counter[str] = Counter()
        self.path = cfg.mission.path.build()
        self.obstacle_plan = obstacle_plan(
            self.path, cfg.mission.map_obstacles(), cfg.mission.avoidance, cfg.law.radius
        )
        self.sensing = None if cfg.mission.sensing is None else SensedShare(
            cfg.mission, self.path, cfg.law
        )  # fmt: skip
        self.wall = wall_clock
        self.table = NeighbourTable(
            vehicle, cfg.stale_after, clock, neighbour_limits(cfg, self.path)
        )
        self.safety = SafetyFilter(cfg.safety)
        self.fds = FdWatch(self.name, self.counters)  # short of descriptors: blind, held
        self.twinned: str | None = None  # a second daemon under our id: held, no take-off
        self.link_watch = LinkWatch(vehicle, cfg.zenoh.reopen_after, cfg.stale_after)
        self.resume = SafetyResume(cfg.safety.resume_after)
        self.actuator = Actuator(autopilot, clock, self.counters, self.name)
        self.publisher = StatePublisher(vehicle)
        self.publish_every = cfg.publish_every_n  # auto resolved at our rate
        self.commands = gate or CommandGate(wall_clock, clock=clock)
        self.tick_log = tick_log or TickLog(None)
        self.origin = GeoPoint(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt)
        self.frame = NedFrame(self.origin)  # the swarm frame, for our position every tick
        self.rule = cfg.mission.leader_rule()
        self.memory = Memory.initial(
            1, None if self.rule is None else LeadMemory.initial(np.array([vehicle]), self.rule)
        )
        self.state = State.CONNECT
        self.reason = "starting"
        self.entered_at = clock()
        self.offboard_seen = False  # the autopilot showed offboard since we entered this state
        self.mode_at_entry = FlightMode.UNKNOWN  # the autopilot's mode when we entered it
        self.climb_from: np.ndarray | None = None  # the horizontal position held while climbing
        self.progress_held: str | None = None  # why the centre does not move on (transit)
        self._held_why: str | None = None
        self.obstacle_ids: list[int] = []
        self.was_armed = False  # at the last tick
        self.first_wait = True  # this process has not left WAIT_READY yet (a restart listens)
        self.flying_when_link_lost = False  # a link loss in flight: resumed on its return
        self.has_flown = False  # this process has streamed setpoints (auto_start: once only)
        self.last_tick_at = clock()
        self.last_command: OperatorCommand | None = None  # its id in the status: the ack
        self.ticks = 0
        self.overruns = 0
        self.early_ticks = 0  # extra ticks on an urgent neighbour state (not in ``ticks``)
        self._last_early = False  # the tick before was an early one
        self._own_pos: tuple[float, float, float] | None = None  # at the last tick
        self._urgent_seen: list[float] | None = None  # the tick record's ``urgent``
        self._near_to: frozenset[int] = frozenset()  # neighbours we were near at our publish
        self._next_status = -math.inf
        self._progress_of: tuple[Memory, State, Progress] | None = None

    # ----------------------------------------------------------------------- tick
    def tick(self, early: str | None = None) -> None:
        """One control tick: observe → decide → act → publish → record. ``early``: why this
        is an early tick (it and the periodic tick after it step over their true elapsed
        time; a periodic tick after a periodic one steps one period)."""
        now = self.clock()
        ap = self.autopilot
        dt = self.dt
        if early is not None or self._last_early:
            dt = min(max(now - self.last_tick_at, MIN_STEP), self.dt)
        self._last_early = early is not None
        if now - self.last_tick_at > STALLED_AFTER and self.state in _LAW_STATES:
            # We were frozen (stopped, swapped out): the autopilot's own failsafe may hold the
            # vehicle now. Taking its hold back is a resume, as after an operator's hold; a
            # LAND or a return it chose is kept (see _inputs).
            log.warning("%s: loop stalled %.1f s: resuming", self.name, now - self.last_tick_at)
            if self.offboard_seen:  # we left it in offboard: what else it shows now, it chose
                self.mode_at_entry = FlightMode.OFFBOARD
            self.entered_at, self.offboard_seen = now, False
            self.counters["stall_resumed"] += 1
        self.last_tick_at = now
        # Observe.
        ap.poll()
        link_up = ap.connected  # judged once: every use in this tick sees the same link
        if self.clock() - now > STALLED_AFTER:
            # Frozen inside this tick (stopped between its clock and here): what it holds is
            # stale, and the link looks lost for the freeze's length. The next tick, a stall
            # resume, judges afresh.
            self.counters["tick_frozen"] += 1
            return
        inbox = self.bus.take()
        self.counters["states_heard"] += inbox.heard
        self.counters["states_missed"] += inbox.missed
        heard = take_in(inbox, self.table, self.commands)
        self.counters.update(heard.rejects)
        self.twinned = self._twinned(now)
        self.safety.blind = self.fds.short(now) or self.twinned
        self._watch_link(inbox, now)
        if heard.command is not None:
            self.last_command = heard.command
            if heard.command.command is Command.CLEAR:
                log.info("%s: operator: cleared %d silent vehicles and %d second daemons",
                         self.name, self.table.ghosts.clear(),
                         self.table.twins.clear())  # fmt: skip
        own = own_state(ap.telemetry, self.frame, now)
        self._own_pos = None if own is None else (own.pos[0], own.pos[1], own.pos[2])
        if self.sensing is not None:
            self._sense(own, inbox.sensed)
        # Decide.
        plan = None
        if self.state in FLYING and own is not None and link_up:
            plan = self._plan(own, heard.alive, now, dt)
        was = self.state
        safety_held = self.state is State.HOLD and self.reason == SAFETY_HOLD
        clear = self.resume.due(
            safety_held,
            link_up and ap.telemetry.mode in _HOLDING_FOR_US,
            safety_held and own is not None and self._trusted(own, heard.alive, now),
            now,
        )
        inputs = self._inputs(own, plan, heard.command, now, link_up, clear)
        self.was_armed = ap.telemetry.armed
        new, why = next_state(was, inputs)
        # Act.
        requests: list[str] = []
        if new is not was:
            log.info("%s: %s → %s (%s)", self.name, was.value, new.value, why)
            self.state, self.reason, self.entered_at = new, why or "", now
            if new is State.CONNECT or was is State.WAIT_READY:
                self.flying_when_link_lost = new is State.CONNECT and was in FLYING
            self.first_wait = self.first_wait and was is not State.WAIT_READY
            self.offboard_seen, self.mode_at_entry = False, ap.telemetry.mode
            self.climb_from = own.pos[:2].copy() if own is not None else None
            if new in FLYING and was not in FLYING:  # a resume starts the filter afresh
                self.safety.reset()
                self.has_flown = True
            if why == SAFETY_RESUME:
                self.counters["safety_resumed"] += 1
            # A pilot or a failsafe that took the vehicle keeps it: our hold is not asked for.
            if not (new is State.HOLD and inputs.autopilot_took_over):
                self.actuator.enter(new)
                requests.append(f"enter {new.value}")
        if plan is not None and new in FLYING:
            requests += self._fly(plan)
        # Publish.
        self._publish(own, now)
        # Record.
        if self.tick_log.due(self.state.value, early is not None):
            self.tick_log.write(self._record(now, own, plan, requests, early))
        self._urgent_seen = None

    def _twinned(self, now: float) -> str | None:
        """Say each second daemon under one vehicle id once (companion.twins); the reason to
        hold while one under ours was heard within ``TWIN_HOLD`` s."""
        twins = self.table.twins
        for msg in twins.new:
            whose = "our" if msg.vehicle == self.vehicle else f"vehicle {msg.vehicle}'s"
            log.error("%s: another companion flies under %s id (boot %d, at %.1f %.1f m): two "
                      "vehicles with one id; kept clear of as an obstacle%s; check the vehicle "
                      "ids and certificates", self.name, whose, msg.boot, msg.pos[0],
                      msg.pos[1], ", holding" if msg.vehicle == self.vehicle else "")  # fmt: skip
        twins.new.clear()
        last = twins.last_heard(self.vehicle)
        return None if last is None or now - last > TWIN_HOLD else TWIN_REASON

    def _start_refused(self) -> bool:
        """No take-off nor resume while a second daemon under our id is heard: both would fly
        into the one slot (the operator's start is refused, counted and said)."""
        if self.state not in (State.READY, State.HOLD) or self.twinned is None:
            return False
        self.counters["start_refused_twin"] += 1
        log.error("%s: start refused: %s", self.name, self.twinned)
        return True

    def _watch_link(self, inbox: Inbox, now: float) -> None:
        """Re-open the bus when a present vehicle went silent to us alone (link_watch)."""
        silent = self.link_watch.observe(now, inbox.alive, (m.vehicle for m in inbox.states))
        if silent:
            log.warning("%s: vehicles %s are present but silent to us, or heard without their "
                        "presence, for %g s: re-opening the Zenoh session", self.name,
                        ", ".join(map(str, silent)), self.link_watch.reopen_after)  # fmt: skip
            if self.bus.reopen():
                self.counters["zenoh_reopens"] += 1
        if self.link_watch.given_up:
            log.warning("%s: vehicles %s: that was the last re-open for their silence; if it "
                        "goes on they are silent to all, not to us alone, until heard again",
                        self.name, ", ".join(map(str, self.link_watch.given_up)))  # fmt: skip

    def _sense(self, own: OwnState | None, shared: dict[int, list[Sensed]]) -> None:
        """Sensed obstacles: what our sensor sees, what neighbours within Rc share; the
        obstacle plan follows what we know."""
        assert self.sensing is not None
        pos = None if own is None or not np.isfinite(own.pos[:2]).all() else own.pos[:2]

        def distance(vid: int) -> float | None:
            entry = self.table.entry(vid)
            if pos is None or entry is None:
                return None
            return math.hypot(entry.msg.pos[0] - pos[0], entry.msg.pos[1] - pos[1])

        new = 0 if pos is None else self.sensing.sense(pos, self.wall())
        new += self.sensing.hear(shared, distance)
        if new:
            self.counters["sensed_new"] += new
            log.info("%s: %d sensed obstacles known", self.name, len(self.sensing.known))
            self.obstacle_plan = self.sensing.plan()

    def _plan(self, own: OwnState, alive: frozenset[int], now: float, dt: float) -> Plan:
        """The flight step for the present state, filtered by the safety filter: the law's
        command among the ring members, kept clear of every obstacle, in every state."""
        vd = altitude_hold(self.cfg.formation_altitude, float(own.pos[2]), self.cfg.climb_speed)
        around = surroundings(self.table, alive, own, self.vehicle, self.cfg, now)
        obstacles = with_map(
            around.obstacles, self.obstacle_plan, own.pos, self.cfg.safety.safety_distance
        )
        members = around.members
        heard = heard_from(members, now)
        offsets = np.zeros((len(members), 3))
        offsets[:, :2] = heard.pos[0] - own.pos[:2]  # where each was last heard, and its age
        if self.state is State.CLIMB:
            entry = self.autopilot.profile.entry_step(self.autopilot.telemetry)
            hold = self.climb_from if self.climb_from is not None else own.pos[:2]
            vn, ve = climb_hold(hold, own.pos)
            cmd = np.array([vn, ve, vd])
            res = self.safety.filter(
                cmd, own, offsets, heard.age[0], False, now, dt, obstacles,
                extra_margin=self.cfg.safety.climb_margin,
            )  # fmt: skip
            return Plan(
                velocity=res.velocity.tolist() if entry.stream else None, request=entry.request,
                value=self.cfg.formation_altitude, action=res.action, cmd_law=cmd.tolist(),
                reasons=[entry.label, *res.reasons], used=[e.msg.vehicle for e in members],
            )  # fmt: skip
        base = self.safety.base_velocity(own.vel, now, dt)
        step = flight_step(
            self.cfg, self.path, self.vehicle, own.pos, base, heard, around.n_live,
            self.memory, dt, obstacles=self.obstacle_plan, rule=self.rule, s_lead=self.dt,
        )  # fmt: skip
        self.memory = step.memory
        held = progress_held(step.result, heard)
        why = None if held is None else held.why
        if why != self._held_why:  # the cause, not every tick's figures
            log.info("%s: progress %s", self.name, f"held: {held}" if held else "moves on")
            self._held_why = why
        self.progress_held = None if held is None else str(held)
        self.obstacle_ids = around.obstacle_ids
        cmd = np.array([step.velocity[0], step.velocity[1], vd])
        res = self.safety.filter(cmd, own, offsets, heard.age[0], _deaf(around), now, dt, obstacles)
        return Plan(
            velocity=None if res.action is Action.HOLD else res.velocity.tolist(),
            action=res.action, cmd_law=cmd.tolist(), reasons=res.reasons,
            used=[e.msg.vehicle for e in members],
        )  # fmt: skip

    def _trusted(self, own: OwnState, alive: frozenset[int], now: float) -> bool:
        """The safety filter would trust this tick's data (asked while holding)."""
        around = surroundings(self.table, alive, own, self.vehicle, self.cfg, now)
        return not untrusted_because(
            self.cfg.safety, own, around.heard, _deaf(around), self.safety.blind
        )

    def _inputs(
        self, own: OwnState | None, plan: Plan | None, command: OperatorCommand | None,
        now: float, link_up: bool, safety_clear: bool = False,
    ) -> Inputs:  # fmt: skip
        ap = self.autopilot
        t = ap.telemetry
        alt = -float(own.pos[2]) if own is not None else 0.0
        # Left offboard by itself: once the autopilot showed offboard in this state (the
        # climb included: a pilot's LAND at 3 m was undone by our next offboard request),
        # or, in a law state, past the grace for showing it (a resume that never took), or
        # within it once the mode changed to one we never ask for there (a pilot's switch
        # during a resume was met by up to three more offboard requests).
        # After a link loss of ours in flight, a mode we never ask for is the autopilot's
        # failsafe's or a pilot's (a swarm flying on must not take its LAND back).
        law_state, foreign = self.state in _LAW_STATES, t.mode not in _HOLDING_FOR_US
        took_over = (
            self.state in FLYING
            and not t.in_offboard
            and (
                self.offboard_seen
                or (law_state and now - self.entered_at > OFFBOARD_GRACE)
                or (law_state and foreign and t.mode != self.mode_at_entry)
            )
        ) or (self.state is State.WAIT_READY and self.flying_when_link_lost and foreign)
        if command is not None and command.command is Command.START and self._start_refused():
            command = None  # counted and said by _start_refused
        return Inputs(
            link_up=link_up, autopilot_ready=t.ready, armed=t.armed, in_air=in_air(t, own),
            altitude_reached=abs(alt - self.cfg.formation_altitude) < 0.5,
            formed=self._phase >= Phase.TRANSIT,
            arrived=self._phase >= Phase.ARRIVED,
            safety_hold=plan is not None and plan.action is Action.HOLD,
            safety_clear=safety_clear,
            autopilot_took_over=took_over,
            swarm_flying=any(e.msg.in_ring and e.msg.flags & ARMED for e in self.table.fresh()),
            listening=self.first_wait and self.state is State.WAIT_READY
            and now - self.entered_at < self.cfg.rejoin_listen,
            disarmed=self.was_armed and not t.armed,
            lost_link_in_flight=self.flying_when_link_lost and t.mode in _HOLDING_FOR_US,
            command=command.command if command is not None else None,
            # Once only: an autopilot found on the ground after a flight (rebooted, the
            # simulator restarted) waits for the operator's start, not a lone take-off.
            auto_start=self.cfg.auto_start and not self.has_flown and self.twinned is None,
            land_on_arrival=self.cfg.on_arrival == "land",
        )  # fmt: skip

    def _fly(self, plan: Plan) -> list[str]:
        """Send the plan's setpoint and start its request; in a law state, ask for offboard
        while the autopilot does not show it yet (a resume after hold, a rejoin)."""
        ap = self.autopilot
        requests = []
        if plan.velocity is not None:
            ap.send_velocity(*plan.velocity)
        wanted = plan.request
        # Offboard is asked for again only until the autopilot shows it in this state: once
        # shown, leaving it is the pilot's or the autopilot's decision, never fought.
        self.offboard_seen |= ap.telemetry.in_offboard
        early = self.clock() - self.entered_at <= OFFBOARD_GRACE
        if wanted is None and self.state in _LAW_STATES and not self.offboard_seen and early:
            wanted = Request.OFFBOARD
        if wanted is not None:
            self.actuator.attempt(wanted, plan.value)
            requests.append(wanted.value)
        return requests

    # ---------------------------------------------------------------- publishing
    @property
    def _phase(self) -> int:
        return int(self.memory.phase[0])

    def _progress(self) -> Progress:
        """Our progress, as published and recorded: made once per memory and state."""
        cached = self._progress_of
        if cached is None or cached[0] is not self.memory or cached[1] is not self.state:
            cached = self._progress_of = (self.memory, self.state, self._make_progress())
        return cached[2]

    def _make_progress(self) -> Progress:
        m = self.memory
        s = float(m.s[0])
        waypoint = int(self.path.waypoint_index(np.array(s)))
        formed = bool(m.law.formed[0])
        in_ring = self.state in FLYING
        return Progress(
            s, float(m.speed[0]), waypoint, self._phase, formed, in_ring, lead_info(m, in_ring),
            slot_info(m, in_ring),
        )  # fmt: skip

    def _publish(self, own: OwnState | None, now: float) -> None:
        t = self.autopilot.telemetry
        if own is not None and np.isfinite(own.pos).all() and np.isfinite(own.vel).all():
            try:
                msg = self.publisher.message(own, t, self._progress(), now)
                near, urgent = self._urgent_to_others(msg)
                if self.publisher.due(msg, urgent, self.publish_every, self.cfg.publish_repeat):
                    self.bus.publish_state(msg, urgent)
                    self.publisher.sent(t, now, msg)
                    self._near_to = near
            except ValueError:  # a value the wire format cannot carry: skip, never crash
                self.counters["publish_error"] += 1
        shared = None if self.sensing is None else self.sensing.outgoing(now)
        if shared is not None:
            try:
                self.bus.publish_sensed(shared)
            except ValueError:
                self.counters["publish_error"] += 1
        if now >= self._next_status:
            self._next_status = now + STATUS_PERIOD
            self.bus.publish_status(self.status())

    def status(self) -> Status:
        """What the operator station sees of us."""
        p, cmd = self._progress(), self.last_command
        return Status(
            vehicle=self.vehicle, state=self.state.value, reason=self.reason, phase=p.phase,
            s=round(p.s, 2), formed=p.formed, neighbours=len(self.table.fresh()),
            last_command=cmd.command.value if cmd else None,
            last_command_id=cmd.id if cmd else None,
            rejects={k: v for k, v in self.counters.items() if k.startswith("reject")},
            overruns=self.overruns, ticks=self.ticks, early_ticks=self.early_ticks,
            zenoh_reopens=self.counters["zenoh_reopens"], states_sent=self.publisher.sent_count,
            states_heard=self.counters["states_heard"],
            states_missed=self.counters["states_missed"],
            progress_held=self.progress_held,
            obstacles=tuple(self.obstacle_ids), **_role(self.memory, self.vehicle),
            **autopilot_status(self.autopilot, self.clock()),
        )  # fmt: skip

    def _record(
        self,
        now: float,
        own: OwnState | None,
        plan: Plan | None,
        requests: list[str],
        early: str | None,
    ) -> TickRecord:
        p = self._progress()
        return TickRecord(
            t=round(now, 4), state=self.state.value, phase=p.phase, s=round(p.s, 3),
            centre_speed=round(p.centre_speed, 3),
            own=None if own is None else _rounded(own),
            neighbours=plan.used if plan else [], cmd_law=plan.cmd_law if plan else None,
            cmd_out=plan.velocity if plan else None,
            action=plan.action.value if plan and self.state in _LAW_STATES else None,
            reasons=plan.reasons if plan else [], requests=requests,
            progress_held=self.progress_held, obstacles=self.obstacle_ids,
            dur_ms=round((self.clock() - now) * 1000.0, 3),
            published_early=self.counters["early_publish"], early=early, urgent=self._urgent_seen,
        )  # fmt: skip

    # ----------------------------------------------------------------------- loop
    def run(self, stop: threading.Event) -> None:
        """Tick at the configured rate until ``stop``; never die on a failed tick."""
        self._announce()
        warm_up(self.cfg)  # the first flying tick must not wait for a compilation
        if threading.current_thread() is threading.main_thread():
            # No full collection walks the start-up's objects again. A packed companion runs
            # on a thread: its host freezes once for all (companion.packed.run_all).
            freeze_after_start()
        next_tick = self.clock()
        errors = 0
        early: str | None = None
        try:
            while not stop.is_set():
                try:
                    self.tick(early)
                    errors = 0
                except Exception:
                    errors += 1
                    self.counters["tick_error"] += 1
                    log.exception("%s: tick failed (%d in a row)", self.name, errors)
                    self._contain(errors)
                if early is None:
                    self.ticks += 1
                    next_tick += self.dt
                else:
                    self.early_ticks += 1
                early = None
                if next_tick - self.clock() > 0:
                    early = self._between_ticks(next_tick, stop)
                else:
                    self.overruns += 1
                    if next_tick - self.clock() < -1.0:
                        next_tick = self.clock()
        finally:
            self.shutdown()

    def _announce(self) -> None:
        """Say once, at start, how often our state goes out (and warn of a spacing the
        offline suites found too wide)."""
        cfg, every = self.cfg, self.publish_every
        log.info("%s: our state every %s at %g Hz (%g s apart; publish_every %s)", self.name,
                 "tick" if every == 1 else f"{every} ticks", cfg.rate_hz, every / cfg.rate_hz,
                 cfg.publish_every)  # fmt: skip
        if (wide := spacing_warning(cfg.publish_every, cfg.rate_hz)) is not None:
            log.warning("%s: %s", self.name, wide)

    def _between_ticks(self, deadline: float, stop: threading.Event) -> str | None:
        """Wait for the next periodic tick on the autopilot link, publishing a surprising
        pose at once (see :mod:`companion.publisher`); in a law state, on the bus's wake-up
        descriptor too while an early tick could still run, looking only at the states that
        arrived (those that came before the window, at its start; after a look that found
        nothing urgent, the next waits :data:`~companion.urgency.LOOK_GAP` of a period, so a
        spread-out swarm's states are judged a few at a time). No polling: ``select``
        sleeps until a message, a state or the deadline; where a wait ends (the window's
        start, a gap's end) the look follows at once, and a look due within
        :data:`WAKE_MERGE` of a wake-up is taken in it. Returns why an early tick is due
        now (None: the periodic tick is)."""
        ap_fd = self.autopilot.fileno()
        bus_fd = self.bus.wake_fd() if self.cfg.early_tick else None
        watch = bus_fd is not None and self.state in _LAW_STATES and not self._last_early
        opens, closes = watch_window(self.last_tick_at, deadline, self.dt)
        early_at, why = math.inf, None
        look_from = opens  # the bus is looked at from then on: the window, then gaps
        while not stop.is_set():
            now = self.clock()
            if now >= early_at:
                return why
            left = min(deadline, early_at) - now
            if left <= 0:
                return None
            # Too late for an early tick (or a look due only as the window closes): the
            # periodic tick takes what arrives.
            watch = watch and now < closes and look_from < closes - WAKE_MERGE
            listen = watch and now >= look_from - WAKE_MERGE  # before: states wait for it
            fds = [fd for fd in (ap_fd, bus_fd if listen else None) if fd is not None]
            wait = min(left, 0.1)  # the stop event is looked at every 0.1 s at least
            if watch and not listen:
                wait = min(wait, look_from - now)
            readable: list[int] = []
            if not fds:  # the driver owns its sockets and the bus cannot wake us: just wait
                stop.wait(wait)
            else:
                try:
                    readable, _, _ = select.select(fds, [], [], wait)
                except (OSError, ValueError):  # the link was closed under us: the tick reopens
                    stop.wait(left)
                    return None
            try:
                if ap_fd is not None and ap_fd in readable:
                    self._telemetry_between_ticks()
                woken = listen and bus_fd in readable
                # A wait for the look's time that ended (or a wake-up just before it), with
                # states waiting: look now, not after one more select that returns at once.
                due = watch and not listen and self.clock() >= look_from - WAKE_MERGE
                due = due and self.bus.arrived()
                if woken or due:
                    arrived, why = self._urgent()
                    if why is not None:
                        watch = False  # one early tick per period at most
                        at = early_tick_at(
                            self.clock(), self.last_tick_at, self._last_early, deadline, self.dt
                        )
                        early_at = math.inf if at is None else at
                        self.counters[f"urgent_{why}"] += 1
                    elif arrived or woken:  # states arriving soon after wait, judged together
                        look_from = next_look(self.clock(), self.dt)
            except Exception:  # the tick will meet it again, and contain it
                self.counters["between_ticks_error"] += 1
                stop.wait(max(0.0, deadline - self.clock()))
                return None
        return None

    def _telemetry_between_ticks(self) -> None:
        """Read the autopilot link; publish at once a pose that departs from the last one."""
        ap = self.autopilot
        seen = ap.telemetry.received
        ap.receive()  # the rest of the poll's work waits for the tick
        now = self.clock()
        if ap.telemetry.received != seen and self.publisher.surprised(ap.telemetry, now):
            self.counters["early_publish"] += 1
            self._publish(own_state(ap.telemetry, self.frame, now), now)

    def _urgent(self) -> tuple[bool, str | None]:
        """Whether the bus brought states since the last look, and why one of them calls
        for an early tick (None: none does)."""
        influence, clearance = self._near_distances()
        states = self.bus.poll_states()
        for msg in states:
            why = urgency(msg, self.table.entry(msg.vehicle), self._own_pos, influence, clearance)
            if why is not None:
                self._urgent_seen = [msg.stamp, round(self.clock(), 4), msg.vehicle]
                return True, why
        return bool(states), None

    def _urgent_to_others(self, msg: StateMsg) -> tuple[frozenset[int], bool]:
        """The neighbours ``msg`` is near (their last states), and whether it may call for
        a neighbour's early tick, so it wakes them: flagged a surprise, or entering the
        influence distance of one it was not within at our last publish
        (:func:`~companion.urgency.entering`)."""
        influence, clearance = self._near_distances()
        around = ((e.msg.vehicle, e.msg.pos) for e in self.table.latest())
        near, entered = entering(msg.pos, around, self._near_to, influence, clearance)
        return near, msg.surprise or entered

    def _near_distances(self) -> tuple[float, float]:
        """The separation influence distance and the vertical clearance: within both, a
        neighbour is near (:func:`~companion.urgency.urgency`)."""
        law = self.cfg.law
        return law.safety_distance * law.repulsion_influence, self.cfg.safety.vertical_clearance

    def _contain(self, errors: int) -> None:
        """After a failed tick: zero velocity; after three in a row, the autopilot's hold."""
        try:
            if self.state in FLYING and self.autopilot.connected:
                if errors >= 3:
                    self.state, self.reason = State.HOLD, "internal error"
                    self.actuator.enter(State.HOLD)
                else:
                    self.autopilot.send_velocity(0.0, 0.0, 0.0)
        except Exception:
            log.exception("%s: could not contain the error", self.name)

    def shutdown(self) -> None:
        """Leave the vehicle holding, never flying on its last setpoint; close everything."""
        ap = self.autopilot
        try:
            if self.state in FLYING and ap.connected:
                self.actuator.enter(State.HOLD)
                deadline = self.clock() + 1.5
                while ap.pending(Request.HOLD) and self.clock() < deadline:
                    ap.poll()
                    time.sleep(0.02)
                log.info("%s: shutdown: hold %s", self.name, ap.result(Request.HOLD))
        finally:
            self.bus.close()
            ap.close()
            self.tick_log.close()
            self.commands.close()


def _rounded(own: OwnState) -> list[float]:
    """Our position and velocity as the tick record holds them, to the millimetre."""
    return [round(x, 3) for x in own.pos.tolist() + own.vel.tolist()]


def _role(memory: Memory, vehicle: int) -> dict[str, Any]:
    role, leader, hop = role_of(memory, vehicle)
    return {"role": role, "leader": leader, "hop": hop}
