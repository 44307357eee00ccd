"""Sensed obstacles (issue 15 §2): sensing range, sharing, dedup, bounds, bad payloads, and
a ring passing an obstacle it did not know of."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pydantic import ValidationError

from companion.bus.codec import PayloadError, StateMsg
from companion.bus.interface import Inbox
from companion.bus.sensed_codec import MAX_SENSED_BYTES, decode_sensed, encode_sensed
from companion.bus.sensed_inbox import MAX_SENSED_SENDERS, SensedInbox
from companion.bus.vocabulary import SwarmKeys
from companion.config import CompanionConfig
from companion.daemon import Companion
from companion.law import DistributedParams
from companion.mission.obstacles import CircleObstacle, PolygonObstacle
from companion.mission.progress import Phase
from companion.mission.sensing import (
    MAX_KNOWN,
    KnownObstacles,
    PlanCache,
    Sensed,
    SensedWorld,
)
from companion.mission.spec import MissionSpec
from companion.sensed_share import SHARE_PERIOD, SensedShare
from swarm_tools.formation_sim import engine
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.evaluate import obstacle_metrics
from tests.unit.companion_fakes import FakeBus, companion
from tests.unit.obstacle_scenarios import DISC as FLEET_DISC
from tests.unit.obstacle_scenarios import fleet_obstacle_offline

DISC = CircleObstacle(centre=(100.0, 0.0), radius=20.0, margin=10.0, sensed=True)
SQUARE = PolygonObstacle(points=[(0, 50), (10, 50), (10, 60), (0, 60)], margin=2.0, sensed=True)
MAPPED = CircleObstacle(centre=(-100.0, 0.0), radius=5.0)
KEYS = SwarmKeys("alpha")


def _mission(**extra: object) -> MissionSpec:
    return MissionSpec.model_validate(
        {
            "path": {"kind": "line", "start": [0, 0], "end": [400, 0], "spacing": 10},
            "obstacles": [MAPPED.model_dump(), DISC.model_dump(), SQUARE.model_dump()],
            "sensing": {"range": 15.0},
            **extra,
        }
    )


def test_a_vehicle_senses_only_within_range_of_the_margin() -> None:
    world = SensedWorld(_mission().obstacles)
    assert world.ids == (1, 2)  # the mapped obstacle is not of the world's sensed ones
    # The disc's margin edge is 30 m from its centre: sensed from 45 m, not from 45.5 m.
    pos = np.array([[55.0, 0.0], [54.5, 0.0], [5.0, 70.0], [5.0, 77.5], [np.nan, 0.0]])
    got = world.detect(pos, 15.0)
    assert got.tolist() == [[True, False], [False, False], [False, True], [False, False],
                            [False, False]]  # fmt: skip
    seen = world.sensed(np.array([55.0, 0.0]), 15.0, 7.0)
    assert [(s.id, s.seen) for s in seen] == [(1, 7.0)]


def test_config_refuses_sensed_obstacles_without_sensing_and_keeps_the_map() -> None:
    with pytest.raises(ValidationError, match=r"mission\.sensing"):
        MissionSpec.model_validate({"obstacles": [DISC.model_dump()]})
    with pytest.raises(ValidationError):
        MissionSpec.model_validate({"sensing": {"range": math.nan}})
    with pytest.raises(ValidationError, match="at most"):
        MissionSpec.model_validate(
            {"sensing": {"range": 5}, "obstacles": [DISC.model_dump()] * (MAX_KNOWN + 1)}
        )
    assert _mission().map_obstacles() == [MAPPED]


def test_known_obstacles_are_deduplicated_and_bounded() -> None:
    known = KnownObstacles(limit=3)
    assert known.add(Sensed(1, DISC, 10.0))
    assert not known.add(Sensed(1, DISC, 12.0))  # later sighting: the first kept
    assert not known.add(Sensed(1, SQUARE, 1.0))  # another geometry on a known id: refused
    assert known.items() == [Sensed(1, DISC, 10.0)]
    assert not known.add(Sensed(1, DISC, 4.0))
    assert known.items()[0].seen == 4.0  # an earlier sighting of the same one wins
    assert known.add_all(Sensed(i, DISC, 0.0) for i in (2, 3, 4, 5)) == 2
    assert len(known) == 3 and known.refused == 2
    assert known.ids() == frozenset({1, 2, 3})


def test_plan_cache_plans_the_map_plus_what_is_known() -> None:
    mission = _mission()
    cache = PlanCache(mission.path.build(), mission.map_obstacles(), mission.avoidance, 150.0)
    alone = cache.plan(frozenset(), {})
    both = cache.plan(frozenset({1}), {1: DISC})
    assert alone is not None and both is not None
    assert len(alone.map.disc_radius) == 1 and len(both.map.disc_radius) == 2
    assert cache.plan(frozenset({1}), {1: DISC}) is both  # built once


def test_codec_round_trip() -> None:
    items = [Sensed(1, DISC, 1_760_000_000.5), Sensed(2, SQUARE, 1_760_000_001.0)]
    assert decode_sensed(encode_sensed(3, items), 3) == items
    with pytest.raises(ValueError):
        encode_sensed(3, [Sensed(1, DISC, 0.0)] * 2)  # duplicate ids
    with pytest.raises(ValueError):
        encode_sensed(3, [Sensed(1, DISC, math.inf)])


def _payload(obstacles: object, vehicle: object = 3, v: object = 1) -> bytes:
    return json.dumps({"v": v, "vehicle": vehicle, "obstacles": obstacles}).encode()


GOOD = {"id": 1, "seen": 5.0, "kind": "circle", "centre": [1, 2], "radius": 3, "margin": 1}
BAD = [
    (b"x" * (MAX_SENSED_BYTES + 1), "oversize"),
    (b"\xff\xfe", "sensed_json"),
    (b"[" * 60_000, "sensed_json"),
    (b"{}", "sensed_format"),
    (_payload([GOOD], v=2), "version"),
    (_payload([GOOD], vehicle=4), "id_mismatch"),
    (_payload([GOOD], vehicle=True), "id_mismatch"),
    (_payload({"a": 1}), "sensed_format"),
    (_payload([GOOD] * (MAX_KNOWN + 1)), "sensed_format"),
    (_payload([GOOD, GOOD]), "sensed_format"),
    (_payload([3]), "sensed_format"),
    (_payload([{**GOOD, "id": -1}]), "sensed_format"),
    (_payload([{**GOOD, "id": True}]), "sensed_format"),
    (_payload([{**GOOD, "seen": "now"}]), "sensed_format"),
    (_payload([{**GOOD, "seen": 1e300}]), "out_of_range"),
    (_payload([{**GOOD, "seen": float("nan")}]), "out_of_range"),
    (_payload([{**GOOD, "radius": float("inf")}]), "sensed_geometry"),
    (_payload([{**GOOD, "centre": [1e12, 0]}]), "sensed_geometry"),
    (_payload([{**GOOD, "kind": "blob"}]), "sensed_geometry"),
    (_payload([{**GOOD, "extra": 1}]), "sensed_geometry"),
    (_payload([{"id": 1, "seen": 1, "kind": "polygon", "points": [[0, 0]] * 40}]), "out_of_range"),
    (_payload([{"id": 1, "seen": 1, "kind": "polygon", "points": 7}]), "sensed_geometry"),
]


@pytest.mark.parametrize(("payload", "reason"), BAD)
def test_bad_payloads_are_refused_with_a_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(PayloadError) as err:
        decode_sensed(payload, 3)
    assert err.value.reason == reason


def test_inbox_keeps_the_newest_per_sender_and_counts_the_bad() -> None:
    inbox = SensedInbox(KEYS, vehicle=0)
    good = encode_sensed(2, [Sensed(1, DISC, 3.0)])
    inbox.arrive(KEYS.sensed(2), 1, b"garbage")
    inbox.arrive(KEYS.sensed(2), len(good), good)  # newest wins
    inbox.arrive(KEYS.sensed(5), 1, b"garbage")
    inbox.arrive(KEYS.sensed(0), len(good), good)  # our own: ignored
    inbox.arrive("swarm/alpha/sensed/007", 1, good)
    inbox.arrive(KEYS.sensed(6), MAX_SENSED_BYTES + 1, None)
    got, rejects = inbox.drain()
    assert got == {2: [Sensed(1, DISC, 3.0)]}
    assert rejects == {"reject_sensed_sensed_json": 1, "reject_key": 1,
                       "reject_sensed_oversize": 1}  # fmt: skip
    assert inbox.drain() == ({}, {})
    for vid in range(MAX_SENSED_SENDERS + 5):
        inbox.arrive(KEYS.sensed(vid + 1), len(good), good)
    got, rejects = inbox.drain()
    assert len(got) == 1 and rejects["reject_excess_sensed"] == 5  # only sender 2's is valid


def test_share_takes_from_senders_within_rc_and_shares_on() -> None:
    law = DistributedParams(radius=150.0, comm_range=300.0, v_max=5.0, safety_distance=5.0)
    share = SensedShare(_mission(), _mission().path.build(), law)
    assert share.outgoing(0.0) is None  # nothing known: nothing shared
    assert share.plan() is not None and len(share.plan().map.disc_radius) == 1  # type: ignore[union-attr]
    far = {7: [Sensed(1, DISC, 2.0)]}
    assert share.hear(far, lambda vid: 301.0) == 0  # out of Rc
    assert share.hear(far, lambda vid: None) == 0  # no state of it
    assert share.hear(far, lambda vid: 299.0) == 1
    plan = share.plan()
    assert plan is not None and len(plan.map.disc_radius) == 2
    assert share.outgoing(1.0) == [Sensed(1, DISC, 2.0)]  # at once when new
    assert share.outgoing(1.0 + SHARE_PERIOD / 2) is None
    assert share.sense(np.array([5.0, 65.0, -10.0]), 9.0) == 1  # the square, 3 m off its margin
    assert [s.id for s in share.outgoing(1.0 + SHARE_PERIOD / 2) or []] == [1, 2]


def _ring_past_a_sensed_obstacle(sensed: bool) -> FormationSimConfig:
    """The fleet scenario offline (10 vehicles, 15 m ring): the obstacle on the line is
    sensed from 4 m of its margin only, less than the ring's diameter."""
    return fleet_obstacle_offline(
        60, sensing={"range": 4.0}, obstacles=[{**FLEET_DISC, "sensed": sensed}]
    )


def test_a_ring_passes_a_sensed_obstacle_keeping_every_hard_requirement() -> None:
    cfg = _ring_past_a_sensed_obstacle(True)
    tr = engine.run(cfg, "obst", cfg.missions["obst"], 0)
    assert tr.obstacles is not None and tr.sensed_seen is not None
    metrics = obstacle_metrics(tr)
    assert metrics["obstacle_violation_steps"] == 0
    assert metrics["partitioned_steps"] == 0  # λ2 > 0 every step
    gaps = tr.pos[:, :, None, :] - tr.pos[:, None, :, :]
    assert (np.hypot(gaps[..., 0], gaps[..., 1]) + np.eye(10) * 1e9).min() >= 3.0
    assert (tr.phase[-1] == Phase.ARRIVED).all()  # every vehicle arrived
    seen = tr.sensed_seen[:, 0]
    assert np.isfinite(seen).all() and (seen > 5.0).all()  # unknown at the start, known at last
    clear = tr.obstacles.map.clearance(tr.pos.reshape(-1, 2)).reshape(tr.pos.shape[:2])
    own = np.array([tr.time[np.argmax(c <= 4.0)] if (c <= 4.0).any() else np.inf
                    for c in clear.T])  # fmt: skip
    assert (seen < own - 0.05).any()  # some learnt it from a neighbour before sensing it


def test_the_sensed_run_is_the_mapped_run_once_known() -> None:
    """A mapped obstacle (sensing set but nothing marked sensed) flies exactly as before."""
    cfg = _ring_past_a_sensed_obstacle(False).model_copy(update={"max_time": 20.0})
    base = cfg.model_copy(
        update={"missions": {"obst": cfg.missions["obst"].model_copy(update={"sensing": None})}}
    )
    a = engine.run(cfg, "obst", cfg.missions["obst"], 1)
    b = engine.run(base, "obst", base.missions["obst"], 1)
    assert a.sensed_seen is not None and a.sensed_seen.shape == (10, 0)
    assert np.array_equal(a.pos, b.pos)


def _daemon() -> Companion:
    cfg = CompanionConfig.model_validate(
        {"mission": {
            "sensing": {"range": 10.0},
            "obstacles": [{"kind": "circle", "centre": [12, 0], "radius": 2, "margin": 2,
                           "sensed": True},
                          {"kind": "circle", "centre": [500, 0], "radius": 2, "sensed": True}],
        }}
    )  # fmt: skip
    return companion(cfg, vehicle=0)


def test_the_daemon_senses_plans_and_shares() -> None:
    c = _daemon()
    assert c.obstacle_plan is None  # nothing on the map
    c.tick()
    assert c.counters["sensed_new"] == 1  # the near one, 8 m from its margin
    assert c.obstacle_plan is not None and len(c.obstacle_plan.map.disc_radius) == 1
    bus = c.bus
    assert isinstance(bus, FakeBus) and [[s.id for s in m] for m in bus.sensed] == [[0]]


def test_the_daemon_takes_shared_obstacles_only_from_neighbours_within_rc() -> None:
    c = _daemon()
    bus = c.bus
    assert isinstance(bus, FakeBus)
    far = DISC.model_copy(update={"centre": (900.0, 0.0)})
    near = StateMsg(3, 7, 1, 0.0, (10.0, -5.0, -20.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, 0)
    bus.inboxes = [
        Inbox(alive=frozenset({0, 3, 4}), sensed={4: [Sensed(9, far, 1.0)]}),  # 4 unheard
        Inbox(alive=frozenset({0, 3}), states=[near], sensed={3: [Sensed(9, far, 1.0)]}),
    ]
    c.tick()
    assert c.sensing is not None and c.sensing.known.ids() == frozenset({0})
    c.tick()
    assert c.sensing.known.ids() == frozenset({0, 9})
    assert c.obstacle_plan is not None and len(c.obstacle_plan.map.disc_radius) == 2
