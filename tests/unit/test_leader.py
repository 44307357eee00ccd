"""Leader mode: roles from claims, the wire's version 3, and the offline swarm's takeover."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.bus import codec
from companion.bus.codec import LeadInfo, PayloadError, StateMsg, decode, encode
from companion.flight import heard_from, lead_info, role_of
from companion.law import DistributedParams, Egos
from companion.mission.leader import (
    NO_HOP,
    NO_LEADER,
    HeardLead,
    LeaderRule,
    LeadMemory,
    decide_roles,
    ring_pace,
)
from companion.mission.path import line_path
from companion.mission.progress import Phase, ProgressInputs, advance_progress
from companion.mission.spec import MissionSpec
from companion.mission.vehicle_step import Heard, Memory, Transit, vehicle_step
from companion.neighbours import Entry
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import run
from swarm_tools.formation_sim.evaluate import evaluate, step_series

RULE = LeaderRule(leader=0, candidates=None, lost_after=2.0)


# ------------------------------------------------------------------------- wire
def _msg(lead: LeadInfo | None) -> StateMsg:
    return StateMsg(3, 7, 1, 0.0, (1.0, 2.0, -8.0), (0.5, 0.0, 0.0), 4.0, 1.5, 0, 1, 0, lead)


def test_version_3_carries_the_leader_view_and_version_2_is_unchanged() -> None:
    assert len(encode(_msg(None))) == codec.SIZE == 56
    lead = LeadInfo((10.0, -4.0), (1.5, 0.25), 2, 3, True, 0.75)
    raw = encode(_msg(lead))
    assert len(raw) == codec.SIZE_LEAD == 80
    back = decode(raw, key_vehicle=3)
    assert back.lead is not None and back.lead.leader == 2 and back.lead.hop == 3
    assert back.lead.centre == pytest.approx(lead.centre) and back.lead.known
    none = decode(encode(_msg(lead._replace(leader=NO_LEADER))), key_vehicle=3)
    assert none.lead is not None and none.lead.leader == NO_LEADER
    assert decode(encode(_msg(None)), key_vehicle=3).lead is None


@pytest.mark.parametrize(
    ("lead", "reason"),
    [
        (LeadInfo((math.nan, 0.0), (0.0, 0.0), 1, 1, True, 0.0), "non_finite"),
        (LeadInfo((0.0, 0.0), (500.0, 0.0), 1, 1, True, 0.0), "out_of_range"),
        (LeadInfo((0.0, 0.0), (0.0, 0.0), 1, 1, True, -1.0), "out_of_range"),
    ],
)
def test_a_bad_leader_view_is_rejected(lead: LeadInfo, reason: str) -> None:
    with pytest.raises(PayloadError) as err:
        decode(encode(_msg(lead)), key_vehicle=3)
    assert err.value.reason == reason


def test_the_version_must_match_the_size() -> None:
    raw = encode(_msg(LeadInfo((0.0, 0.0), (0.0, 0.0), 1, 1, True, 0.0)))
    with pytest.raises(PayloadError, match="version"):
        decode(b"\x02" + raw[1:], key_vehicle=3)
    with pytest.raises(PayloadError, match="version"):
        decode(b"\x03" + encode(_msg(None))[1:], key_vehicle=3)


# ------------------------------------------------------------------------- roles
def _claims(leader: list[int], age: list[float], hop: list[int]) -> HeardLead:
    k = len(leader)
    out = HeardLead.empty(1, k)
    out.leader[0], out.age[0], out.hop[0] = leader, age, hop
    out.known[0] = True
    return out


def _roles(ego: int, memory: LeadMemory, nbrs: list[int], claims: HeardLead, rule=RULE):
    k = len(nbrs)
    return decide_roles(
        np.array([ego]), memory, np.array([nbrs]), np.ones((1, k), dtype=bool),
        np.full((1, k), 0.1), claims, rule, 0.1,
    )  # fmt: skip


def test_the_hop_index_is_one_more_than_the_nearest_parent() -> None:
    mem = LeadMemory.initial(np.array([5]), RULE)
    roles = _roles(5, mem, [1, 2, 3], _claims([0, 0, 0], [0.2, 0.3, 0.1], [1, 2, 1]))
    assert roles.hop.tolist() == [2] and roles.leader.tolist() == [0]
    assert roles.parents[0].tolist() == [True, False, True]
    assert roles.age[0] == pytest.approx(0.2)  # the freshest news, plus its message's age
    assert not roles.leading[0]


def test_news_older_than_lost_after_elects_the_lowest_live_candidate() -> None:
    fresh = LeadMemory.initial(np.array([3]), RULE)
    mem = LeadMemory(fresh.leader, np.array([1.95]), fresh.hop, fresh.centre,
                     fresh.centre_vel, fresh.known)  # fmt: skip
    assert not _roles(3, fresh, [4, 6], _claims([0], [5.0], [1])).leading[0]  # waits first
    stale = _claims([0, 0], [1.95, 1.95], [1, 2])  # + 0.1 s message age: 2.05 s ≥ 2 s
    lower = _roles(3, mem, [2, 4], stale)  # 2 is a live, lower candidate: it will claim
    assert not lower.leading[0] and lower.hop.tolist() == [NO_HOP]
    alone = _roles(3, mem, [4, 6], stale)
    assert alone.leading[0] and alone.takeover[0] and alone.hop.tolist() == [0]
    picky = LeaderRule(0, frozenset({1, 4}), 2.0)  # 3 does not carry the path
    assert not _roles(3, mem, [4, 6], stale, picky).leading[0]


def test_a_leader_steps_down_for_a_fresh_lower_claim_only() -> None:
    mem = LeadMemory.initial(np.array([4]), LeaderRule(4, None, 2.0))
    assert _roles(4, mem, [6], _claims([6], [0.0], [0])).leading[0]
    down = _roles(4, mem, [2], _claims([2], [0.5], [0]))
    assert not down.leading[0] and down.leader.tolist() == [2] and down.hop.tolist() == [1]
    assert _roles(4, mem, [2], _claims([2], [5.0], [0])).leading[0]  # news of a dead one


def test_a_follower_hears_no_leader_for_lost_after_before_anyone_claims() -> None:
    rule = LeaderRule(NO_LEADER, None, 0.35)
    mem = LeadMemory.initial(np.array([1]), rule)
    empty = HeardLead.empty(1, 0)
    ticks = 0
    while not _roles(1, mem, [], empty, rule).leading[0]:
        r = _roles(1, mem, [], empty, rule)
        mem = LeadMemory(r.leader, r.age, r.hop, mem.centre, mem.centre_vel, mem.known)
        ticks += 1
    assert ticks == 3  # 0.1, 0.2, 0.3 s wait; the fourth tick (0.4 s ≥ 0.35 s) claims


# ------------------------------------------------------------------- vehicle step
def test_a_follower_never_looks_at_the_path() -> None:
    params = DistributedParams(radius=20.0, comm_range=100.0, safety_distance=2.0)
    lead = _claims([0, 0], [0.0, 0.0], [0, 1])
    lead.centre[0] = [[5.0, 1.0], [5.0, 1.0]]
    lead.centre_vel[0] = [[1.0, 0.0], [1.0, 0.0]]
    heard = Heard(
        pos=np.array([[[25.0, 1.0], [5.0, 21.0]]]), vel=np.zeros((1, 2, 2)),
        ids=np.array([[0, 1]]), valid=np.ones((1, 2), dtype=bool), age=np.full((1, 2), 0.1),
        phase=np.full((1, 2), int(Phase.TRANSIT)), s=np.array([[30.0, 29.0]]),
        speed=np.full((1, 2), 1.0), formed=np.ones((1, 2), dtype=bool), lead=lead,
    )  # fmt: skip
    memory = Memory.initial(1, LeadMemory.initial(np.array([2]), RULE))
    outs = []
    for end in ((100.0, 0.0), (0.0, -300.0)):
        out = vehicle_step(
            Egos(np.array([[-15.0, 1.0]]), np.zeros((1, 2)), np.array([2])), heard,
            np.array([3]), memory, Transit(line_path((0.0, 0.0), end, 10.0), 1.0, 0.5),
            params, 0.1, s_lead=0.0, extrapolate=True, rule=RULE,
        )  # fmt: skip
        outs.append(out)
    a, b = outs
    assert a.velocity == pytest.approx(b.velocity) and np.abs(a.velocity).max() > 0
    assert a.memory.lead is not None and b.memory.lead is not None
    assert a.memory.lead.centre == pytest.approx(b.memory.lead.centre)
    # The parent (hop 0) only, extrapolated over its age + one period: 5 + 1 × 0.2.
    assert a.memory.lead.centre[0] == pytest.approx([5.2, 1.0])
    assert a.memory.lead.hop.tolist() == [1] and a.memory.s[0] == pytest.approx(30.2)


# ------------------------------------------------------------------------- pace
def test_the_leaders_pace_falls_with_the_worst_gap_down_to_its_floor() -> None:
    gap = np.array([0.0, 0.3, 1.0, 3.0, 8.0, np.nan])
    assert ring_pace(gap, 0.5).tolist() == pytest.approx([1.0, 0.97, 0.9, 0.7, 0.5, 0.5])
    assert ring_pace(gap, 0.0).tolist() == pytest.approx([1.0, 0.97, 0.9, 0.7, 0.2, 0.0])


def _unformed_transit(pace: np.ndarray | None) -> ProgressInputs:
    return ProgressInputs(
        phase=np.array([Phase.TRANSIT]), s=np.array([50.0]), speed=np.array([2.0]),
        formed=np.array([False]), nbr_phase=np.full((1, 1), int(Phase.TRANSIT)),
        nbr_s=np.array([[40.0]]), nbr_speed=np.array([[2.0]]), nbr_age=np.zeros((1, 1)),
        nbr_formed=np.array([[False]]), nbr_valid=np.ones((1, 1), dtype=bool),
        pred=np.array([0]), succ=np.array([0]), pace=pace,
    )  # fmt: skip


def test_an_unformed_ring_slows_to_its_pace_in_transit_instead_of_stopping() -> None:
    speeds = {}
    for name, pace in (("stop", None), ("graded", np.array([0.6]))):
        inp = _unformed_transit(pace)
        for _ in range(40):  # 4 s at 0.1 s: past any ramp at 0.5 m/s²
            _, s, speed = advance_progress(inp, 2.0, 0.5, 0.1, 1000.0)
            inp = ProgressInputs(**{**inp.__dict__, "s": s, "speed": speed})
        speeds[name] = float(speed[0])
    assert speeds["stop"] == 0.0  # path mode, and leader mode at min_pace 0
    assert speeds["graded"] == pytest.approx(1.2)


def test_the_pace_floor_is_configured_per_mission() -> None:
    spec = MissionSpec.model_validate({"guidance": "leader", "leader": {"min_pace": 0.8}})
    rule = spec.leader_rule()
    assert rule is not None and rule.min_pace == 0.8
    assert MissionSpec(guidance="leader").leader.rule().min_pace == 0.5
    with pytest.raises(ValueError):
        MissionSpec.model_validate({"leader": {"min_pace": 1.5}})


def test_a_new_leader_with_a_hole_in_its_ring_paces_by_its_worst_gap() -> None:
    # Vehicle 1 leads (it took over), in transit at 1 m/s; its ring of 7 sits on 8 slots
    # with vehicle 0's slot empty: not formed, worst gap 3/4 too wide.
    path = line_path((0.0, 0.0), (500.0, 0.0), 10.0)
    centre = path.point(np.array([50.0]))[0]
    ang = 2 * np.pi * np.arange(1, 8) / 8
    ring = centre + 15.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    k = 6
    heard = Heard(
        pos=ring[None, 1:], vel=np.tile([1.0, 0.0], (1, k, 1)), ids=np.arange(2, 8)[None],
        valid=np.ones((1, k), dtype=bool), age=np.full((1, k), 0.1),
        phase=np.full((1, k), int(Phase.TRANSIT)), s=np.full((1, k), 50.0),
        speed=np.full((1, k), 1.0), formed=np.zeros((1, k), dtype=bool),
        lead=_claims([1] * k, [0.1] * k, [1] * k),
    )  # fmt: skip
    lead = LeadMemory(np.array([1]), np.zeros(1), np.zeros(1, dtype=np.int64),
                      centre[None], np.array([[1.0, 0.0]]), np.ones(1, dtype=bool))  # fmt: skip
    memory = Memory.initial(1, lead)
    memory = Memory(memory.law, np.array([int(Phase.TRANSIT)]), np.array([50.0]),
                    np.array([1.0]), lead)  # fmt: skip
    params = DistributedParams(radius=15.0, comm_range=100.0, safety_distance=2.0)
    for min_pace in (0.0, 0.5, 1.0):  # a hole of one: the floor does not matter
        rule = LeaderRule(leader=0, candidates=None, lost_after=2.0, min_pace=min_pace)
        out = vehicle_step(
            Egos(ring[:1], np.array([[1.0, 0.0]]), np.array([1])), heard, np.array([7]),
            memory, Transit(path, 2.0, 0.5), params, 0.1, s_lead=0.0, extrapolate=True,
            rule=rule,
        )  # fmt: skip
        assert not out.law.state.formed[0] and out.law.gap_error[0] == pytest.approx(0.75, abs=0.02)
        want = 2.0 * ring_pace(out.law.gap_error, min_pace)[0]
        assert out.memory.speed[0] == pytest.approx(1.0 + np.clip(want - 1.0, -0.05, 0.05))
        assert out.memory.speed[0] == pytest.approx(1.05)  # on toward 2 × (1 − 0.1 × 0.75)


# --------------------------------------------------------------- offline swarm
def _swarm(
    removal: float | None, comm_range: float = 100.0, min_pace: float = 0.5
) -> FormationSimConfig:
    return FormationSimConfig(
        n=8, dt=0.1, max_time=140.0, vehicle_a_max=3.0,
        distributed=DistributedParams(radius=15.0, comm_range=comm_range, safety_distance=2.0),
        comms={"update_rate": 10.0, "delay": 0.1, "loss": 0.05, "stale_after": 1.0},
        start={"size": 20.0, "offset": (-10.0, -10.0), "min_spacing": 3.0},
        removals=[] if removal is None else [{"vehicle": 0, "at": removal}],
        missions={"line": MissionSpec(
            path={"kind": "line", "start": (0.0, 0.0), "end": (200.0, 0.0), "spacing": 10.0},
            transit_speed=2.0, guidance="leader", leader={"min_pace": min_pace},
        )},
    )  # fmt: skip


def test_the_swarm_elects_a_new_leader_and_goes_on(min_pace: float = 0.5) -> None:
    cfg = _swarm(removal=40.0, min_pace=min_pace)
    tr = run(cfg, "line", cfg.missions["line"], 1)
    assert tr.leader is not None
    t_loss = round(40.0 / cfg.dt)
    assert (tr.leader[t_loss - 1] == 0).all()  # everyone followed vehicle 0
    live = tr.alive[-1]
    assert (tr.leader[-1][live] == 1).all()  # the lowest live id took over
    # Resumed: the new leader's progress moves on at the transit speed within 10 s.
    s1 = tr.s[:, 1]
    after = t_loss + round(10.0 / cfg.dt)
    speed = (s1[after + 10] - s1[after]) / (10 * cfg.dt)
    assert speed == pytest.approx(2.0, abs=0.2)
    assert s1[-1] > s1[t_loss] + 100.0
    # Nobody's centre stood still for more than 3 s between the loss and the arrival.
    end = int(np.argmax(tr.phase[:, 1] == Phase.ARRIVED))
    assert end > after
    moving = np.diff(tr.s[t_loss:end, live], axis=0) > 0
    assert _longest_false(moving) * cfg.dt <= 3.0
    # Until it brakes for the end, the new leader's centre never drops below min_pace × the
    # transit speed (a ring of 8 re-forms fast enough that the old stop-and-wait passed this
    # too; the hole test above is the one that fails without the pace).
    brake = end - round(2.0 / 0.5 / cfg.dt)  # 2 m/s at 0.5 m/s²
    speed1 = np.diff(s1[t_loss:brake]) / cfg.dt
    assert speed1.min() >= min_pace * 2.0 - 1e-6, speed1.min()


def test_a_synchronous_swarm_elects_within_lost_after_and_stays_on_a_curved_path() -> None:
    # The paper's update (1 s steps, no delay: heard in the step it is sent). News of the
    # dead leader, relayed among followers, must age by a step per relay, or nobody elects
    # until the hop count runs out (255 s) and the ring flies straight off a curved path.
    sine = {"kind": "sine", "length": 300.0, "amplitude": 40.0, "wavelength": 150.0}
    cfg = _swarm(removal=30.0).model_copy(update={"dt": 1.0, "max_time": 200.0})
    cfg = FormationSimConfig.model_validate(
        {**cfg.model_dump(), "comms": {}, "vehicle_a_max": None,
         "missions": {"sine": {**cfg.missions["line"].model_dump(), "path": sine}}}
    )  # fmt: skip
    tr = run(cfg, "sine", cfg.missions["sine"], 1)
    assert tr.leader is not None
    live = tr.alive[-1]
    k = round(30.0 / cfg.dt)
    assert (tr.leader[k - 1] == 0).all()
    assert (tr.leader[k + 5][live] == 1).all()  # lost_after (2 s) and a relay or two
    off = [tr.path.distance_to(tr.pos[j][live].mean(axis=0)) for j in range(k, len(tr.time))]
    assert max(off) < 0.5 * cfg.distributed.radius
    # And a relay's age must not grow so fast that two hops look like a lost leader.
    far = FormationSimConfig.model_validate(
        {**cfg.model_dump(), "removals": [],
         "distributed": {**cfg.distributed.model_dump(), "comm_range": 25.0}}
    )  # fmt: skip
    tr = run(far, "sine", far.missions["sine"], 1)
    assert tr.hop is not None and tr.leader is not None
    assert tr.hop[-1].max() == 2 and (tr.leader[round(30.0 / cfg.dt) :] == 0).all()


def test_followers_out_of_the_leaders_range_follow_through_others() -> None:
    cfg = _swarm(removal=None, comm_range=25.0)  # R = 15: the far side is two hops away
    tr = run(cfg, "line", cfg.missions["line"], 1)
    assert tr.hop is not None
    m = evaluate(tr, cfg.thresholds, 1.0, step_series(tr))
    assert tr.hop[-1].max() == 2 and tr.hop[-1].min() == 0  # multi-hop, and one leader
    assert m["formed"] and m["arrived"] and m["transit_gap_cv_max"] <= 0.05
    assert m["safety_violation_steps"] == 0


def _longest_false(moving: np.ndarray) -> int:
    longest = 0
    for col in moving.T:
        run_ = 0
        for m in col:
            run_ = 0 if m else run_ + 1
            longest = max(longest, run_)
    return longest


# ------------------------------------------------------------------------ daemon
def test_the_daemon_reads_and_writes_the_leader_view() -> None:
    lead = LeadInfo((10.0, -4.0), (1.5, 0.25), 0, 0, True, 0.0)
    entries = [Entry(_msg(lead)._replace(vehicle=0), 9.9), Entry(_msg(None), 9.8)]
    heard = heard_from(entries, 10.0)
    assert heard.lead is not None
    assert heard.lead.leader[0].tolist() == [0, NO_LEADER]  # a version 2 sender: no claim
    assert heard.lead.hop[0].tolist() == [0, NO_HOP] and heard.lead.known[0].tolist() == [1, 0]
    assert heard_from(entries[1:], 10.0).lead is None
    memory = Memory.initial(1, LeadMemory.initial(np.array([2]), RULE))
    assert role_of(memory, 2) == ("follower", 0, None)
    assert role_of(Memory.initial(1), 2) == ("", None, None)
    assert lead_info(memory, in_ring=False) is None  # on the ground: never keeps a leader alive
    sent = lead_info(memory, in_ring=True)
    assert sent is not None and sent.leader == 0 and sent.hop == NO_HOP and not sent.known
    assert decode(encode(_msg(sent)), key_vehicle=3).lead == sent
