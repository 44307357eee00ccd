"""Leader guidance (``mission.guidance: leader``): the paper's case 2, decentralised.

Only the leader flies the path; every other vehicle follows the *centre estimate* of the
neighbours nearer the leader (the paper's hierarchy of hop indices, eq. 6). Each vehicle
publishes whom it takes for the leader, how old its freshest news of that leader is (the
leader publishes 0; a relay adds the age of the message it heard), its hop index, and the
centre it flies around with that centre's velocity.

Per step, the same rule on every vehicle:

* **Claims.** A heard claim is fresh while its sender has a hop index and its leader age
  plus the message's age is below ``lost_after``. Ages grow in real time, so news of a dead
  leader expires everywhere at about the same instant: no count to infinity.
* **Follow.** Among fresh claims, the lowest leader id wins; the hop index is one more than
  the smallest hop among its claims, and the neighbours at that smallest hop are the
  *parents*: their centres, extrapolated by velocity × age, are averaged into ours, and
  their progress (phase, ``s``, speed) is copied.
* **Lead.** A leader keeps hop 0 and age 0, and steps down when it hears a fresh claim of a
  lower id.
* **Elect.** A vehicle whose news of its leader is ``lost_after`` old claims the lead if it
  is a candidate (it carries the path) and hears no live candidate with a lower id; the
  lowest id among the live candidates thus ends up leading (the higher claims step down).
  The new leader takes over from the furthest progress it has heard.
* **Pace.** In transit the leader moves ``s`` on at the transit speed × :func:`ring_pace`
  while its ring is not formed (a lost vehicle, a new leader): slower the worse the ring's
  worst gap (10 % per empty slot), down to ``min_pace``, so the swarm re-forms on the move
  instead of standing still.
* **Gap.** Without parents a vehicle dead-reckons its centre at its last velocity, and
  brakes it only once the swarm has been leaderless for ``2 × lost_after``.

The module is pure: arrays in, arrays out, for B egos (the daemon: B = 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

NO_LEADER = -1
NO_HOP = 255  # hop index of a vehicle that has no fresh leader (fits the wire's u8)
# The leader's slow-down per empty slot's worth of worst gap while its ring re-forms: one
# lost vehicle costs 10 % of the transit speed (measured: slower re-forms no faster, see
# docs/benchmarks/leader.md), a wider hole more, down to LeaderRule.min_pace.
PACE_PER_SLOT = 0.1


@dataclass(frozen=True)
class LeaderRule:
    """The rule every vehicle evaluates alike (from ``mission.leader``)."""

    leader: int  # the configured first leader, NO_LEADER to elect one from the start
    candidates: frozenset[int] | None  # ids that carry the path (None: every vehicle)
    lost_after: float  # seconds without news of the leader before electing
    min_pace: float = 0.5  # the leader's least speed ÷ transit speed while its ring re-forms

    def is_candidate(self, ids: IntArray) -> BoolArray:
        if self.candidates is None:
            return np.ones(ids.shape, dtype=bool)
        return np.isin(ids, np.fromiter(self.candidates, dtype=np.int64, count=-1))


@dataclass(frozen=True)
class LeadMemory:
    """Per ego (B,): whom it follows and the centre it flies around."""

    leader: IntArray
    age: FloatArray  # seconds since the freshest news of ``leader``
    hop: IntArray
    centre: FloatArray  # (B, 2), for the instant of the next tick
    centre_vel: FloatArray  # (B, 2)
    known: BoolArray  # a centre has been heard or computed

    @classmethod
    def initial(cls, ids: IntArray, rule: LeaderRule) -> LeadMemory:
        """Nobody has heard anything; the configured leader leads."""
        b = ids.shape[0]
        me = ids == rule.leader
        return cls(
            np.full(b, rule.leader, dtype=np.int64),
            np.zeros(b),
            np.where(me, 0, NO_HOP).astype(np.int64),
            np.zeros((b, 2)),
            np.zeros((b, 2)),
            np.zeros(b, dtype=bool),
        )

    def select(self, index: IntArray) -> LeadMemory:
        return LeadMemory(
            self.leader[index], self.age[index], self.hop[index], self.centre[index],
            self.centre_vel[index], self.known[index],
        )  # fmt: skip

    def put(self, index: IntArray, part: LeadMemory) -> LeadMemory:
        def put(a: NDArray, values: NDArray) -> NDArray:
            out = a.copy()
            out[index] = values
            return out

        return LeadMemory(
            put(self.leader, part.leader), put(self.age, part.age), put(self.hop, part.hop),
            put(self.centre, part.centre), put(self.centre_vel, part.centre_vel),
            put(self.known, part.known),
        )  # fmt: skip


@dataclass(frozen=True)
class HeardLead:
    """What each neighbour slot published of its leader view (B, K …), as sent."""

    leader: IntArray
    age: FloatArray  # its leader age at its state instant
    hop: IntArray
    centre: FloatArray  # (B, K, 2): stands for the state instant + s_lead
    centre_vel: FloatArray  # (B, K, 2)
    known: BoolArray

    @classmethod
    def empty(cls, b: int, k: int) -> HeardLead:
        """Slots that carry no leader view (a sender in path mode, an old message)."""
        return cls(
            np.full((b, k), NO_LEADER, dtype=np.int64), np.full((b, k), np.inf),
            np.full((b, k), NO_HOP, dtype=np.int64), np.zeros((b, k, 2)), np.zeros((b, k, 2)),
            np.zeros((b, k), dtype=bool),
        )  # fmt: skip


@dataclass(frozen=True)
class Roles:
    """This step's decision per ego: leader id, its age, hop, parents (B, K), takeover."""

    leader: IntArray
    age: FloatArray
    hop: IntArray
    parents: BoolArray  # (B, K) the neighbours whose centre and progress we follow
    leading: BoolArray  # (B,) this ego leads
    takeover: BoolArray  # (B,) this ego has just become the leader


def decide_roles(
    ids: IntArray,
    memory: LeadMemory,
    nbr_ids: IntArray,
    usable: BoolArray,
    msg_age: FloatArray,
    heard: HeardLead,
    rule: LeaderRule,
    dt: float,
) -> Roles:
    """Claims, follow, lead and elect, as in the module docstring.

    ``usable`` (B, K): fresh, live and within communication range; ``msg_age`` (B, K) the
    seconds since each message's state instant.
    """
    claim_age = heard.age + np.where(usable, msg_age, np.inf)
    fresh = usable & (heard.leader >= 0) & (claim_age < rule.lost_after)
    fresh &= heard.leader != ids[:, None]  # an echo of our own old claim
    fresh &= heard.hop < NO_HOP  # a sender that has no fresh leader itself
    big = np.iinfo(np.int64).max
    best = np.where(fresh, heard.leader, big).min(axis=1, initial=big)
    have = best < big
    of_best = fresh & (heard.leader == best[:, None])
    best_age = np.where(of_best, claim_age, np.inf).min(axis=1, initial=np.inf)
    min_hop = np.where(of_best, heard.hop, NO_HOP).min(axis=1, initial=NO_HOP)
    parents = of_best & (heard.hop == min_hop[:, None])

    was_leading = memory.leader == ids
    step_down = was_leading & have & (best < ids)
    keep_leading = was_leading & ~step_down
    # Followers: the best fresh claim, else news of the old leader ages.
    age = np.where(have, best_age, memory.age + dt)
    leader = np.where(have, best, memory.leader)
    lost = ~keep_leading & ~have & (age >= rule.lost_after)
    lower_candidate = usable & rule.is_candidate(nbr_ids) & (nbr_ids < ids[:, None])
    elect = lost & rule.is_candidate(ids) & ~lower_candidate.any(axis=1)
    leading = keep_leading | elect
    hop = np.where(have, np.minimum(min_hop + 1, NO_HOP), NO_HOP)
    return Roles(
        leader=np.where(leading, ids, leader).astype(np.int64),
        age=np.where(leading, 0.0, age),
        hop=np.where(leading, 0, hop).astype(np.int64),
        parents=parents & ~leading[:, None],
        leading=leading,
        takeover=elect,
    )


@dataclass(frozen=True)
class Follow:
    """A follower's centre and progress taken from its parents (B …); ``has`` where any."""

    has: BoolArray
    centre: FloatArray
    centre_vel: FloatArray
    phase: IntArray
    s: FloatArray
    speed: FloatArray


def follow_parents(
    parents: BoolArray,
    heard: HeardLead,
    lead_age: FloatArray,
    nbr_phase: IntArray,
    nbr_s: FloatArray,
    nbr_speed: FloatArray,
) -> Follow:
    """The parents' mean centre and velocity and their furthest progress, extrapolated
    over ``lead_age`` (B, K): from each message's instant to the instant computed for."""
    use = parents & heard.known
    count = use.sum(axis=1)
    has = count > 0
    w = use / np.maximum(count, 1)[:, None]
    ahead = heard.centre + heard.centre_vel * lead_age[..., None]
    centre = np.einsum("bk,bkd->bd", w, ahead)
    centre_vel = np.einsum("bk,bkd->bd", w, heard.centre_vel)
    s_ahead = np.where(use, nbr_s + nbr_speed * lead_age, -np.inf)
    lead = np.argmax(s_ahead, axis=1) if s_ahead.shape[1] else np.zeros(len(has), dtype=int)
    rows = np.arange(len(has))
    k = s_ahead.shape[1]

    def pick(a: NDArray, fill: float) -> NDArray:
        return a[rows, lead] if k else np.full(len(has), fill)

    phase = np.where(use, nbr_phase, -1).max(axis=1, initial=-1)
    return Follow(
        has, centre, centre_vel, phase.astype(np.int64), pick(s_ahead, 0.0), pick(nbr_speed, 0.0)
    )


def ring_pace(gap_error: FloatArray, min_pace: float) -> FloatArray:
    """The leader's target speed ÷ transit speed while its ring is not formed, from the
    law's worst relative gap error in its view (1: a slot empty; NaN: none heard): less by
    ``PACE_PER_SLOT`` per empty slot's worth of error, never below ``min_pace``."""
    error = np.nan_to_num(np.maximum(gap_error, 0.0), nan=np.inf)
    pace = np.clip(1.0 - PACE_PER_SLOT * error, min_pace, 1.0)
    return np.asarray(pace, dtype=np.float64)


def dead_reckon(
    memory: LeadMemory, age: FloatArray, rule: LeaderRule, brake: float, dt: float
) -> tuple[FloatArray, FloatArray]:
    """A parentless vehicle's next centre and velocity: on at its last velocity, braking at
    ``brake`` m/s² once leaderless for 2 × ``lost_after``."""
    v = memory.centre_vel
    speed = np.hypot(v[:, 0], v[:, 1])
    braking = age >= 2.0 * rule.lost_after
    slower = np.where(braking, np.maximum(speed - brake * dt, 0.0), speed)
    scale = np.where(speed > 0, slower / np.maximum(speed, 1e-12), 0.0)
    vel = v * scale[:, None]
    return memory.centre + vel * dt, vel
