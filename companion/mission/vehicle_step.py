"""One vehicle control step for B egos: the law, then progress along the path.

The daemon calls it with B = 1 each tick, the offline simulator with the egos due to
update; both keep only their own timing and I/O.

Timing, the one way neighbour ages are read. Each heard message carries a state (position,
velocity) taken at its *state instant*, ``age`` seconds before this tick on the receiver's
clock, and an arc length ``s`` that stands for the state instant plus ``s_lead``:

* ``s_lead = 0`` when a sender publishes before it updates: the ``s`` it sends is the one
  its last update computed for now (the offline simulator);
* ``s_lead = dt`` when a sender publishes right after it updates: the ``s`` it sends is
  already the one for its next tick, one control period ahead (the daemon, every vehicle
  at the same rate).

The ``s`` this step computes stands for this tick + ``dt``: it is the centre the next tick
flies to. So a heard ``s`` is extrapolated by its speed over ``age + (dt − s_lead)``.
Positions are extrapolated by velocity × ``age`` to this tick when ``extrapolate``, and the
separation guard widens its margin by ``age``.

With obstacles (:attr:`Transit.obstacles`), the ring radius follows the plan at the
centre's arc length, the vehicles an obstacle deflects are left out of the formed test
(:func:`companion.mission.avoidance.passing`), and
:func:`companion.mission.avoidance.avoid_obstacles` has the last word on the law's
velocity; in leader mode too (a follower reads the plan at the arc length it copies from
its parents).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.law import (
    DistributedParams,
    Egos,
    LawOutput,
    LawState,
    Neighbours,
    RingTarget,
    distributed_step,
)
from companion.mission.avoidance import ObstaclePlan, avoid_obstacles, passing
from companion.mission.leader import (
    HeardLead,
    LeaderRule,
    LeadMemory,
    dead_reckon,
    decide_roles,
    follow_parents,
    ring_pace,
)
from companion.mission.path import Path
from companion.mission.progress import Phase, ProgressInputs, advance_progress

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

ALTITUDE_GAIN = 0.8  # 1/s: vertical speed per metre of altitude error


@dataclass(frozen=True)
class Heard:
    """What each ego holds of its K neighbour slots, as the messages carry it (B, K …).

    ``pos`` is as published (not extrapolated); ``age`` is finite wherever ``valid``
    (entries that are not valid are ignored, whatever they hold).
    """

    pos: FloatArray  # (B, K, 2)
    vel: FloatArray  # (B, K, 2)
    ids: IntArray  # (B, K)
    valid: BoolArray  # (B, K) fresh and from a live vehicle
    age: FloatArray  # (B, K) seconds from the message's state instant to this tick
    phase: IntArray  # (B, K)
    s: FloatArray  # (B, K) stands for the state instant + s_lead
    speed: FloatArray  # (B, K) the sender's centre speed along the path
    formed: BoolArray  # (B, K)
    lead: HeardLead | None = None  # leader mode: each slot's leader view (None: none heard)
    slot: FloatArray | None = None  # (B, K) each one's slot bearing, rad (None/NaN: unknown)


@dataclass(frozen=True)
class Memory:
    """What a vehicle carries from one step to the next (B,): law modes and progress."""

    law: LawState
    phase: IntArray
    s: FloatArray  # arc length of the centre, for the instant of the next tick
    speed: FloatArray  # the centre's speed along the path, m/s
    lead: LeadMemory | None = None  # leader mode only
    slot: FloatArray | None = None  # bearing of the own slot about the centre, rad (published)

    @classmethod
    def initial(cls, batch: int, lead: LeadMemory | None = None) -> Memory:
        """Forming at the start of the path, at rest (``lead``: in leader mode)."""
        return cls(
            LawState.initial(batch),
            np.full(batch, int(Phase.FORM), dtype=np.int64),
            np.zeros(batch),
            np.zeros(batch),
            lead,
        )

    def select(self, index: IntArray) -> Memory:
        """The memory of a subset of egos."""
        lead = None if self.lead is None else self.lead.select(index)
        slot = None if self.slot is None else self.slot[index]
        return Memory(
            self.law.select(index), self.phase[index], self.s[index], self.speed[index], lead,
            slot,
        )  # fmt: skip

    def put(self, index: IntArray, part: Memory) -> Memory:
        """A copy with the egos at ``index`` replaced by ``part``."""

        def put(a: NDArray, values: NDArray) -> NDArray:
            out = a.copy()
            out[index] = values
            return out

        law = LawState(
            alpha=put(self.law.alpha, part.law.alpha),
            beta=put(self.law.beta, part.law.beta),
            formed=put(self.law.formed, part.law.formed),
            noise=put(self.law.noise, part.law.noise),
        )
        lead = None
        if self.lead is not None and part.lead is not None:
            lead = self.lead.put(index, part.lead)
        slot = part.slot
        if part.slot is not None:
            mine = np.full(len(self.s), np.nan) if self.slot is None else self.slot
            slot = put(mine, part.slot)
        return Memory(
            law, put(self.phase, part.phase), put(self.s, part.s), put(self.speed, part.speed),
            lead, slot,
        )  # fmt: skip


@dataclass(frozen=True)
class Transit:
    """How the centre moves along the path once formed."""

    path: Path
    speed: float  # m/s
    accel: float  # m/s²
    obstacles: ObstaclePlan | None = None


@dataclass(frozen=True)
class StepResult:
    """Horizontal velocity command (B, 2), the memory for the next step, and the law's
    output for logs (pred/succ ids, guard, errors)."""

    velocity: FloatArray
    memory: Memory
    law: LawOutput


def vehicle_step(
    egos: Egos,
    heard: Heard,
    n_live: IntArray,
    memory: Memory,
    transit: Transit,
    params: DistributedParams,
    dt: float,
    *,
    s_lead: float,
    extrapolate: bool,
    rule: LeaderRule | None = None,
) -> StepResult:
    """One control step for every ego; timing as in the module docstring.

    ``egos.vel`` is where the slew limit starts from (see :class:`Egos`); ``n_live`` (B,)
    the number of vehicles in the swarm, the ego included; ``dt`` the control period.
    With a ``rule`` (leader mode, :mod:`companion.mission.leader`) only the leader uses the
    path; ``memory.lead`` must then be set.
    """
    age = heard.age
    pos = heard.pos + heard.vel * age[..., None] if extrapolate else heard.pos
    if rule is not None:
        return _leader_step(
            egos, heard, pos, n_live, memory, transit, params, dt, s_lead, rule
        )  # fmt: skip
    path = transit.path
    centre_vel = path.tangent(memory.s) * memory.speed[:, None]
    centre = path.point(memory.s)
    plan = transit.obstacles
    radius = None if plan is None else plan.radius.at(memory.s)
    egos, excused = _excuse(egos, pos, heard, memory, centre, centre_vel, radius, plan, params)
    out = distributed_step(
        egos,
        Neighbours(pos, heard.vel, heard.ids, heard.valid, age, heard.slot, excused),
        RingTarget(centre, centre_vel, n_live, radius),
        memory.law,
        params,
        dt,
    )  # fmt: skip
    velocity = _avoid(egos, out, centre_vel, pos, heard, plan, params, dt)
    phase, s, speed = advance_progress(
        ProgressInputs(
            phase=memory.phase,
            s=memory.s,
            speed=memory.speed,
            formed=out.state.formed,
            nbr_phase=heard.phase,
            nbr_s=heard.s,
            nbr_speed=heard.speed,
            nbr_age=age + (dt - s_lead),
            nbr_formed=heard.formed,
            nbr_valid=heard.valid,
            pred=_slot_of(heard, out.pred_id),
            succ=_slot_of(heard, out.succ_id),
            pace=_passing_pace(egos, excused, out.gap_error, plan),
        ),
        transit.speed,
        transit.accel,
        dt,
        path.length,
    )
    return StepResult(
        velocity, Memory(out.state, phase, s, speed, None, _bearing(out, centre)), out
    )


def _leader_step(
    egos: Egos,
    heard: Heard,
    pos: FloatArray,
    n_live: IntArray,
    memory: Memory,
    transit: Transit,
    params: DistributedParams,
    dt: float,
    s_lead: float,
    rule: LeaderRule,
) -> StepResult:
    """Leader mode: roles, then the law around the leader's or the parents' centre, then
    the leader's progress along the path or the followers' copy of their parents'."""
    lm = memory.lead
    if lm is None:
        raise ValueError("leader mode needs memory.lead")
    B, K = heard.valid.shape
    hl = heard.lead if heard.lead is not None else HeardLead.empty(B, K)
    reach = params.comm_range * (1.0 + params.range_tolerance)
    dist = np.hypot(*(pos - egos.pos[:, None, :]).transpose(2, 0, 1))
    usable = heard.valid & (dist <= reach)
    lead_age = heard.age + (dt - s_lead)
    # A relayed leader view was decided (dt − s_lead) before its state instant: its age is
    # read over that too (else a synchronous simulator relays news of a dead leader at a
    # constant age and elects nobody until the hop count runs out); a leader's own claim
    # is as fresh as its message.
    claim_age = np.where(hl.hop == 0, heard.age, lead_age)
    roles = decide_roles(egos.ids, lm, heard.ids, usable, claim_age, hl, rule, dt)
    fol = follow_parents(roles.parents, hl, lead_age, heard.phase, heard.s, heard.speed)
    path = transit.path
    on_path = roles.leading & ~roles.takeover
    known = lm.known | fol.has | on_path
    centre = np.where(
        on_path[:, None],
        path.point(memory.s),
        np.where(lm.known[:, None], lm.centre, np.where(fol.has[:, None], fol.centre, egos.pos)),
    )
    centre_vel = np.where(
        on_path[:, None],
        path.tangent(memory.s) * memory.speed[:, None],
        np.where(lm.known[:, None], lm.centre_vel, fol.centre_vel),
    )
    plan = transit.obstacles  # the map as in path mode, its radius at the s we hold
    radius = None if plan is None else plan.radius.at(memory.s)
    egos, excused = _excuse(egos, pos, heard, memory, centre, centre_vel, radius, plan, params)
    out = distributed_step(
        egos,
        Neighbours(pos, heard.vel, heard.ids, heard.valid, heard.age, None, excused),
        RingTarget(centre, centre_vel, n_live, radius),
        memory.law,
        params,
        dt,
    )
    # The leader: progress as in path mode, adopting others' progress only on takeover, and
    # slowing down by how badly its ring is formed instead of stopping (ring_pace).
    phase, s, speed = advance_progress(
        ProgressInputs(
            phase=memory.phase, s=memory.s, speed=memory.speed, formed=out.state.formed,
            nbr_phase=heard.phase, nbr_s=heard.s, nbr_speed=heard.speed, nbr_age=lead_age,
            nbr_formed=heard.formed, nbr_valid=heard.valid & roles.takeover[:, None],
            pred=_slot_of(heard, out.pred_id), succ=_slot_of(heard, out.succ_id),
            pace=ring_pace(out.gap_error, rule.min_pace),
        ),
        transit.speed, transit.accel, dt, path.length,
    )  # fmt: skip
    reckoned, reckoned_vel = dead_reckon(lm, roles.age, rule, transit.accel, dt)
    reckoned_speed = np.hypot(reckoned_vel[:, 0], reckoned_vel[:, 1])
    lead, has = roles.leading, fol.has
    phase = np.where(lead, phase, np.where(has, fol.phase, memory.phase))
    s = np.where(lead, s, np.where(has, fol.s, memory.s + reckoned_speed * dt))
    speed = np.where(lead, speed, np.where(has, fol.speed, reckoned_speed))
    next_centre = np.where(
        lead[:, None], path.point(s), np.where(has[:, None], fol.centre, reckoned)
    )
    next_vel = np.where(
        lead[:, None],
        path.tangent(s) * speed[:, None],
        np.where(has[:, None], fol.centre_vel, reckoned_vel),
    )
    velocity = _avoid(egos, out, centre_vel, pos, heard, plan, params, dt)
    velocity = np.where(known[:, None], velocity, 0.0)  # no centre yet: hover
    new_lead = LeadMemory(roles.leader, roles.age, roles.hop, next_centre, next_vel, known)
    memory_out = Memory(out.state, phase.astype(np.int64), s, speed, new_lead)
    return StepResult(velocity, memory_out, out)


def _excuse(
    egos: Egos,
    pos: FloatArray,
    heard: Heard,
    memory: Memory,
    centre: FloatArray,
    centre_vel: FloatArray,
    radius: FloatArray | None,
    plan: ObstaclePlan | None,
    params: DistributedParams,
) -> tuple[Egos, BoolArray | None]:
    """The egos marked and the neighbours (B, K) an obstacle deflects
    (:func:`companion.mission.avoidance.passing`), each judged alike from where it is
    (``pos``: the neighbours as the law sees them) and its slot as it published it
    (bearing about the centre; unknown: its own bearing), looked ahead as in :func:`_avoid`.
    Without a map: the egos as they are and None."""
    if plan is None or radius is None:
        return egos, None
    B, K = heard.valid.shape
    ahead = centre_vel * (plan.spec.follow_distance / params.v_max)
    own = np.full(B, np.nan) if memory.slot is None else memory.slot
    theirs = np.full((B, K), np.nan) if heard.slot is None else heard.slot
    points = np.concatenate([egos.pos[:, None, :], pos], axis=1)  # (B, 1 + K, 2)
    rel = points - centre[:, None, :]
    bearing = np.concatenate([own[:, None], theirs], axis=1)
    bearing = np.where(np.isfinite(bearing), bearing, np.arctan2(rel[..., 1], rel[..., 0]))
    slot = centre[:, None, :] + radius[:, None, None] * np.stack(
        [np.cos(bearing), np.sin(bearing)], axis=-1
    )
    ahead = np.broadcast_to(ahead[:, None, :], slot.shape)
    flat = (a.reshape(-1, 2) for a in (points, slot, ahead))
    deflected = passing(plan, *flat).reshape(B, 1 + K)
    marked = Egos(egos.pos, egos.vel, egos.ids, deflected[:, 0])
    return marked, deflected[:, 1:] & heard.valid


def _passing_pace(
    egos: Egos, excused: BoolArray | None, gap_error: FloatArray, plan: ObstaclePlan | None
) -> FloatArray | None:
    """Path mode's pace while the ring is not formed (B,): while an obstacle deflects the
    ego or a neighbour it hears, the centre slows by how badly the ring is formed
    (:func:`companion.mission.leader.ring_pace`), down to ``passing_pace``, instead of
    stopping; elsewhere 0 (None: no map, or ``passing_pace`` 0: stop). Stopped, the ring
    waits for a formed test that cannot pass while it presses against the margin: its
    vehicles bunch at the margin's sides, the spacing error spreads around the ring, and
    the centre never moves on (50 vehicles stood for good 154 m from a disc on the line)."""
    if plan is None or excused is None or egos.excused is None or plan.spec.passing_pace <= 0:
        return None
    deflected = egos.excused | excused.any(axis=1)
    pace = ring_pace(gap_error, plan.spec.passing_pace)
    return np.where(deflected, pace, 0.0)


def _avoid(
    egos: Egos,
    out: LawOutput,
    centre_vel: FloatArray,
    pos: FloatArray,
    heard: Heard,
    plan: ObstaclePlan | None,
    params: DistributedParams,
    dt: float,
) -> FloatArray:
    """The law's velocity kept clear of the map (path and leader mode alike). The slot is
    looked ahead to where it will be once the follow distance is crossed at full speed: a
    slot about to pass over an obstacle is followed around early, one at rest in plain
    view next to a margin is flown to straight."""
    if plan is None:
        return out.velocity
    ahead = out.slot + centre_vel * (plan.spec.follow_distance / params.v_max)
    velocity, _ = avoid_obstacles(
        egos.pos, out.velocity, pos, heard.valid, heard.age, plan, params, dt, slot=ahead
    )
    return velocity


def _bearing(out: LawOutput, centre: FloatArray) -> FloatArray:
    """Each ego's slot bearing about the centre it flew around: what it publishes for the
    ring relay (:func:`companion.law.ring.ring_rotation`)."""
    rel = out.slot - centre
    return np.arctan2(rel[:, 1], rel[:, 0])


def _slot_of(heard: Heard, wanted: IntArray) -> IntArray:
    """Per ego, the slot (into K) of the valid neighbour with id ``wanted``, −1 if none."""
    B, K = heard.valid.shape
    if K == 0:
        return np.full(B, -1, dtype=np.int64)
    if B == 1:  # a daemon's batch of one: the first match, as argmax finds it
        want = int(wanted[0])
        found = -1
        if want >= 0:
            for k, (ok, vid) in enumerate(
                zip(heard.valid[0].tolist(), heard.ids[0].tolist(), strict=True)
            ):
                if ok and vid == want:
                    found = k
                    break
        return np.array([found], dtype=np.int64)
    match = heard.valid & (heard.ids == wanted[:, None]) & (wanted[:, None] >= 0)
    return np.where(match.any(axis=1), match.argmax(axis=1), -1).astype(np.int64)


def altitude_hold(formation_altitude: float, pos_down: float, climb_speed: float) -> float:
    """Vertical (down) velocity toward the formation altitude, at most ``climb_speed``.

    ``pos_down`` is the NED down coordinate (−altitude); positive result = descend.
    """
    alt_err = formation_altitude + pos_down  # > 0: below the target
    return min(max(-ALTITUDE_GAIN * alt_err, -climb_speed), climb_speed)  # np.clip's order
