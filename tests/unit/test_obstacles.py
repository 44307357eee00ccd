"""Obstacles of a known map: geometry, the ring radius plan, and passing them."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from companion.law import DistributedParams, Egos
from companion.mission.avoidance import avoid_obstacles, obstacle_plan, with_map
from companion.mission.leader import LeaderRule, LeadMemory
from companion.mission.obstacles import (
    AvoidanceSpec,
    CircleObstacle,
    ObstacleMap,
    PolygonObstacle,
)
from companion.mission.path import line_path
from companion.mission.progress import Phase
from companion.mission.spec import MissionSpec
from companion.mission.vehicle_step import (
    Heard,
    Memory,
    StepResult,
    Transit,
    vehicle_step,
)
from companion.safety import Obstacles, OwnState, SafetyConfig, SafetyFilter
from swarm_tools.formation_sim import engine
from tests.unit.obstacle_scenarios import DISC as FLEET_DISC
from tests.unit.obstacle_scenarios import fleet_obstacle_offline

PARAMS = DistributedParams(radius=150.0, comm_range=300.0, v_max=5.0, safety_distance=5.0)
SQUARE = PolygonObstacle(points=[(0, 0), (10, 0), (10, 10), (0, 10)], margin=2.0)
DISC = CircleObstacle(centre=(100.0, 0.0), radius=20.0, margin=10.0)


def test_clearance_is_signed_distance_from_the_margin() -> None:
    omap = ObstacleMap.build([DISC, SQUARE])
    got = omap.clearance(np.array([[100.0, 40.0], [5.0, 5.0], [5.0, -3.0], [50.0, 50.0]]))
    assert got[0] == pytest.approx(10.0)  # 40 from the centre: 20 radius, 10 margin
    assert got[1] == pytest.approx(-7.0)  # inside the square, 5 from its edges
    assert got[2] == pytest.approx(1.0)  # 3 below the square, margin 2
    assert got[3] > 20.0


def test_polygon_without_area_is_refused() -> None:
    with pytest.raises(ValidationError):
        PolygonObstacle(points=[(0, 0), (1, 1), (2, 2)])


def test_mission_reads_obstacles_from_config() -> None:
    m = MissionSpec.model_validate(
        {"obstacles": [{"kind": "circle", "centre": [1, 2], "radius": 3}, SQUARE.model_dump()]}
    )
    assert [o.kind for o in m.obstacles] == ["circle", "polygon"]


def _gate(half_width: float) -> list[PolygonObstacle]:
    """Two posts across the x axis at x = 500, their inner edges ``half_width`` off it."""
    h = half_width
    return [
        PolygonObstacle(points=[(480, h), (520, h), (520, h + 100), (480, h + 100)], margin=10),
        PolygonObstacle(points=[(480, -h), (480, -h - 100), (520, -h - 100), (520, -h)], margin=10),
    ]


def test_ring_shrinks_through_a_gate_at_a_bounded_slope() -> None:
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    spec = AvoidanceSpec()
    plan = obstacle_plan(path, list(_gate(110.0)), spec, 150.0)
    assert plan is not None
    r = plan.radius.radius
    assert r[0] == pytest.approx(150.0) and r[-1] == pytest.approx(150.0)
    assert plan.radius.at(np.array([500.0]))[0] == pytest.approx(110 - 10 - spec.clearance)
    assert np.all(np.abs(np.diff(r)) <= spec.radius_slope * np.diff(plan.radius.s) + 1e-9)


def test_small_obstacles_do_not_shrink_the_ring() -> None:
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    plan = obstacle_plan(path, [CircleObstacle(centre=(500, 0), radius=20)], AvoidanceSpec(), 150)
    assert plan is not None
    assert np.all(plan.radius.radius == 150.0)
    assert obstacle_plan(path, [], AvoidanceSpec(), 150.0) is None


def _fly_past(goal_x: float, steps: int, dt: float = 1.0) -> np.ndarray:
    """One vehicle heading straight through DISC toward (goal_x, 0), the hook having the
    last word each step; returns its track."""
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    plan = obstacle_plan(path, [DISC], AvoidanceSpec(), 150.0)
    assert plan is not None
    pos = np.array([[0.0, 0.0]])
    track = [pos[0].copy()]
    none = np.zeros((1, 0, 2))
    for _ in range(steps):
        want = np.array([goal_x, 0.0]) - pos[0]
        v = want / max(np.hypot(*want), 1e-9) * min(5.0, float(np.hypot(*want)))
        vel, _ = avoid_obstacles(
            pos, v[None], none, np.zeros((1, 0), dtype=bool), np.zeros((1, 0)), plan, PARAMS, dt
        )
        pos = pos + vel * dt
        track.append(pos[0].copy())
    return np.array(track)


def test_a_vehicle_never_enters_a_margin_and_follows_the_boundary_past_it() -> None:
    track = _fly_past(200.0, 120)
    clearance = ObstacleMap.build([DISC]).clearance(track)
    assert clearance.min() >= 0.0
    assert np.hypot(*(track[-1] - [200.0, 0.0])) < 1.0  # not stuck behind it


def test_guard_keeps_neighbours_apart_next_to_an_obstacle() -> None:
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    plan = obstacle_plan(path, [DISC], AvoidanceSpec(), 150.0)
    assert plan is not None
    pos = np.array([[65.0, 0.0]])  # 5 m outside the margin
    nbr = np.array([[[65.0, 6.0]]])  # 1 m outside the safety distance, to the left
    vel, changed = avoid_obstacles(
        pos, np.array([[5.0, 5.0]]), nbr, np.ones((1, 1), dtype=bool), np.zeros((1, 1)),
        plan, PARAMS, 1.0,
    )  # fmt: skip
    assert changed[0]
    assert vel[0, 0] <= 2.5 + 1e-9  # half of the 5 m left to the margin
    assert vel[0, 1] <= 0.5 + 1e-9  # half of the 1 m left to the neighbour


def test_safety_filter_gets_the_map_near_us_only() -> None:
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    far = PolygonObstacle(points=[(500, 500), (510, 500), (510, 510)], margin=2.0)
    plan = obstacle_plan(path, [DISC, far], AvoidanceSpec(), 150.0)
    base = Obstacles(np.zeros((0, 2)), np.zeros(0))
    near = with_map(base, plan, np.array([60.0, 0.0, -10.0]), 5.0)
    assert len(near.offsets) == 1  # the disc; the triangle is far away
    assert near.offsets[0] == pytest.approx([20.0, 0.0])
    assert near.margins[0] == pytest.approx(5.0)  # 10 m margin less the filter's 5 m
    assert with_map(base, None, np.zeros(3), 5.0) is base


def test_safety_filter_keeps_a_small_margin_as_the_law_does() -> None:
    """A margin below the filter's safety distance: the filter keeps the map's margin (the
    law's), not the larger safety distance, so it does not hold what the law slides past."""
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    small = CircleObstacle(centre=(100.0, 0.0), radius=20.0, margin=2.0)
    plan = obstacle_plan(path, [small], AvoidanceSpec(), 150.0)
    base = Obstacles(np.zeros((0, 2)), np.zeros(0))
    near = with_map(base, plan, np.array([76.0, 0.0, -10.0]), 5.0)
    assert 5.0 + near.margins[0] == pytest.approx(2.0)
    # At 4 m from the edge (2 m outside the margin) the filter lets it move on along the edge.
    cfg = SafetyConfig(safety_distance=5.0)
    own = OwnState(np.array([76.0, 0.0, -10.0]), np.array([0.5, 1.0, 0.0]), 0.0)
    res = SafetyFilter(cfg).filter(
        np.array([0.5, 1.0, 0.0]), own, np.zeros((0, 3)), np.zeros(0), False, 0.0, 0.1, near
    )
    assert res.velocity[0] == pytest.approx(0.5)  # 0.5 m/s toward it: within its bound


def test_vehicle_step_aims_at_the_planned_radius() -> None:
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    plan = obstacle_plan(path, list(_gate(110.0)), AvoidanceSpec(), 150.0)
    assert plan is not None
    memory = Memory.initial(1)
    memory = Memory(memory.law, memory.phase, np.array([500.0]), np.array([0.0]))
    empty = np.zeros((1, 0))
    heard = Heard(
        pos=np.zeros((1, 0, 2)), vel=np.zeros((1, 0, 2)), ids=empty.astype(np.int64),
        valid=empty.astype(bool), age=empty, phase=empty.astype(np.int64), s=empty,
        speed=empty, formed=empty.astype(bool),
    )  # fmt: skip
    for transit, want in ((Transit(path, 2.0, 0.5, plan), 90.0), (Transit(path, 2.0, 0.5), 150.0)):
        res = vehicle_step(
            Egos(np.array([[500.0, 60.0]]), np.zeros((1, 2)), np.array([0])), heard,
            np.array([1]), memory, transit, PARAMS, 0.1, s_lead=0.0, extrapolate=True,
        )  # fmt: skip
        slot = res.law.slot[0]
        assert np.hypot(slot[0] - 500.0, slot[1]) == pytest.approx(want)


def test_blocks_names_the_pieces_in_the_straight_way() -> None:
    omap = ObstacleMap.build([DISC, SQUARE])  # pieces: the disc, then the square's 4 edges
    through = omap.blocks(np.array([50.0, 0.0]), np.array([150.0, 0.0]))
    assert through[0] and not through[1:].any()
    beside = omap.blocks(np.array([50.0, 31.0]), np.array([150.0, 31.0]))  # 1 m outside
    assert not beside.any()
    across = omap.blocks(np.array([5.0, -5.0]), np.array([5.0, 15.0]))  # crosses the square
    assert not across[0] and across[1] and across[3] and not across[2] and not across[4]
    grazing = omap.blocks(np.array([11.5, -5.0]), np.array([11.5, 15.0]))  # 1.5 m off x = 10
    assert grazing[1:4].all() and not grazing[4]  # the x = 10 edge and its corners; margin 2
    clear = omap.blocks(np.array([12.5, -5.0]), np.array([12.5, 15.0]))
    assert not clear.any()


def test_a_slot_in_plain_view_by_a_margin_is_flown_to_straight() -> None:
    """The 10-vehicle fleet's stall: a slot 4 m outside a margin, within the follow
    distance. Turning the approach aside kept the vehicle off its slot and the ring
    unformed; only a slot behind the obstacle is followed around to."""
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    plan = obstacle_plan(path, [DISC], AvoidanceSpec(), 150.0)
    assert plan is not None
    pos = np.array([[62.0, 3.0]])  # 8 m outside the margin, inside the follow distance
    law = np.array([[1.6, -1.2]])  # toward the slot at (66, 0), 4 m outside the margin
    none = np.zeros((1, 0, 2)), np.zeros((1, 0), dtype=bool), np.zeros((1, 0))
    args = (pos, law, *none, plan, PARAMS, 0.1)
    vel, changed = avoid_obstacles(*args, slot=np.array([[66.0, 0.0]]))
    assert not changed[0] and vel[0] == pytest.approx(law[0])
    behind, changed = avoid_obstacles(*args, slot=np.array([[140.0, 0.0]]))
    assert changed[0] and behind[0, 0] < law[0, 0]  # turned along the boundary
    unknown, _ = avoid_obstacles(*args, slot=np.array([[np.nan, np.nan]]))
    assert unknown[0] == pytest.approx(behind[0])  # no slot: every near piece, as before


def test_ten_vehicles_pass_the_fleet_obstacle_as_fast_as_the_free_path() -> None:
    """The fleet scenario offline (15 m ring, obstacle 4 m outside a slot at the first path
    point): boundary following of slots in plain view slowed it to 41 s (the daemon's
    fleet stalled); the obstacle-free path takes 33 s."""
    cfg = fleet_obstacle_offline(45)
    tr = engine.run(cfg, "obst", cfg.missions["obst"], 0)
    assert tr.obstacles is not None
    arrived = (tr.phase == Phase.ARRIVED).all(axis=1)
    assert arrived.any() and tr.time[np.argmax(arrived)] <= 36.0
    assert tr.obstacles.map.clearance(tr.pos.reshape(-1, 2)).min() >= 0.0
    gaps = tr.pos[:, :, None, :] - tr.pos[:, None, :, :]
    dist = np.hypot(gaps[..., 0], gaps[..., 1]) + np.eye(10) * 1e9
    assert dist.min() >= 3.0


def test_ten_vehicles_sense_the_fleet_obstacle_and_pass_it_as_fast() -> None:
    """The fleet test's sensed variant offline (the disc off the map, sensed within 8 m):
    every vehicle comes to know it before it matters, and the pass is the known map's."""
    sensed = [{**FLEET_DISC, "sensed": True}]
    cfg = fleet_obstacle_offline(45, obstacles=sensed, sensing={"range": 8})
    tr = engine.run(cfg, "obst", cfg.missions["obst"], 0)
    assert tr.obstacles is not None and tr.sensed_seen is not None
    assert np.isfinite(tr.sensed_seen).all() and tr.sensed_seen.min() > 0.0  # learnt in flight
    arrived = (tr.phase == Phase.ARRIVED).all(axis=1)
    assert arrived.any() and tr.time[np.argmax(arrived)] <= 36.0
    assert tr.obstacles.map.clearance(tr.pos.reshape(-1, 2)).min() >= 0.0


def test_leader_mode_uses_the_obstacle_plan() -> None:
    """Leader mode flies the same map: on the path the leader's step is path mode's, ring
    radius plan and boundary following included (one code path)."""
    path = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
    plan = obstacle_plan(path, [*_gate(110.0), DISC], AvoidanceSpec(), 150.0)
    rule = LeaderRule(0, None, 2.0)
    empty = np.zeros((1, 0))
    heard = Heard(
        pos=np.zeros((1, 0, 2)), vel=np.zeros((1, 0, 2)), ids=empty.astype(np.int64),
        valid=empty.astype(bool), age=empty, phase=empty.astype(np.int64), s=empty,
        speed=empty, formed=empty.astype(bool),
    )  # fmt: skip
    base = Memory.initial(1, LeadMemory.initial(np.array([0]), rule))

    def step(s: float, at: tuple[float, float], leader: bool) -> StepResult:
        memory = Memory(
            base.law, base.phase, np.array([s]), np.array([0.0]), base.lead if leader else None
        )
        return vehicle_step(
            Egos(np.array([at]), np.zeros((1, 2)), np.array([0])), heard, np.array([1]),
            memory, Transit(path, 2.0, 0.5, plan), PARAMS, 1.0, s_lead=0.0, extrapolate=True,
            rule=rule if leader else None,
        )  # fmt: skip

    gate = step(500.0, (500.0, 60.0), True)
    assert np.hypot(*(gate.law.slot[0] - [500.0, 0.0])) == pytest.approx(90.0)
    for s, at in ((500.0, (500.0, 60.0)), (0.0, (62.0, 3.0))):  # at the gate; by the disc
        leader, path_mode = step(s, at, True), step(s, at, False)
        assert leader.memory.lead is not None and leader.memory.lead.leader[0] == 0
        assert leader.velocity == pytest.approx(path_mode.velocity)
