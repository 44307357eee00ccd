"""The one vehicle step (law + progress): the daemon's case B = 1, and its timing rule."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from companion.law import DistributedParams, Egos, LawState, RingTarget, distributed_step
from companion.law.types import Neighbours
from companion.mission import Phase, ProgressInputs, advance_progress, line_path
from companion.mission.path import Path
from companion.mission.vehicle_step import (
    Heard,
    Memory,
    Transit,
    altitude_hold,
    vehicle_step,
)

PATH = line_path((0.0, 0.0), (1000.0, 1000.0), 10.0)
PARAMS = DistributedParams(a_max=3.0)
DT = 0.05
TRANSIT_SPEED, TRANSIT_ACCEL = 2.0, 0.5


@dataclass
class Msg:
    """What the daemon's neighbour table holds of one sender (its StateMsg fields used)."""

    vehicle: int
    pos: np.ndarray
    vel: np.ndarray
    phase: int
    s: float
    speed: float
    formed: bool
    received: float


@dataclass
class DaemonMemory:
    law_state: LawState
    phase: int
    s: float
    centre_speed: float


def _old_fly(
    own_pos: np.ndarray,
    base_vel: np.ndarray,
    vehicle: int,
    entries: list[Msg],
    n_live: int,
    mem: DaemonMemory,
    now: float,
    extrapolate: bool,
) -> tuple[np.ndarray, DaemonMemory, list[int]]:
    """The daemon's ``_fly`` glue before the shared step (law_view + law + progress)."""
    k = len(entries)
    pos = np.array([e.pos[:2] for e in entries], dtype=np.float64).reshape(1, k, 2)
    vel = np.array([e.vel[:2] for e in entries], dtype=np.float64).reshape(1, k, 2)
    age = np.maximum(0.0, now - np.array([e.received for e in entries])).reshape(1, k)
    nids = np.array([e.vehicle for e in entries], dtype=np.int64).reshape(1, k)
    if extrapolate:
        pos = pos + vel * age[..., None]
    nbrs = Neighbours(pos, vel, nids, np.ones((1, k), dtype=bool), age)
    centre = PATH.point(np.array([mem.s]))
    centre_vel = PATH.tangent(np.array([mem.s])) * mem.centre_speed
    out = distributed_step(
        Egos(own_pos[None, :2], base_vel[None, :], np.array([vehicle])),
        nbrs,
        RingTarget(centre, centre_vel, np.array([n_live])),
        mem.law_state,
        PARAMS,
        DT,
    )
    ids = [e.vehicle for e in entries]
    index = {v: i for i, v in enumerate(ids)}
    phase, s, speed = advance_progress(
        ProgressInputs(
            phase=np.array([mem.phase]),
            s=np.array([mem.s]),
            speed=np.array([mem.centre_speed]),
            formed=out.state.formed,
            nbr_phase=np.array([[e.phase for e in entries]], dtype=np.int64).reshape(1, -1),
            nbr_s=np.array([[e.s for e in entries]], dtype=float).reshape(1, -1),
            nbr_speed=np.array([[e.speed for e in entries]], dtype=float).reshape(1, -1),
            nbr_age=np.array([[now - e.received for e in entries]], dtype=float).reshape(1, -1),
            nbr_formed=np.array([[e.formed for e in entries]], dtype=bool).reshape(1, -1),
            nbr_valid=np.ones((1, len(entries)), dtype=bool),
            pred=np.array([index.get(int(out.pred_id[0]), -1)]),
            succ=np.array([index.get(int(out.succ_id[0]), -1)]),
        ),
        TRANSIT_SPEED,
        TRANSIT_ACCEL,
        DT,
        PATH.length,
    )
    new = DaemonMemory(out.state, int(phase[0]), float(s[0]), float(speed[0]))
    return out.velocity[0], new, [int(out.pred_id[0]), int(out.succ_id[0])]


def _daemon_call(
    own_pos: np.ndarray,
    base_vel: np.ndarray,
    vehicle: int,
    entries: list[Msg],
    n_live: int,
    memory: Memory,
    now: float,
    extrapolate: bool,
) -> tuple[np.ndarray, Memory, list[int]]:
    """The call the daemon makes: raw heard positions, one age per message, s_lead = dt."""
    k = len(entries)
    heard = Heard(
        pos=np.array([e.pos[:2] for e in entries], dtype=np.float64).reshape(1, k, 2),
        vel=np.array([e.vel[:2] for e in entries], dtype=np.float64).reshape(1, k, 2),
        ids=np.array([e.vehicle for e in entries], dtype=np.int64).reshape(1, k),
        valid=np.ones((1, k), dtype=bool),
        age=np.maximum(0.0, now - np.array([e.received for e in entries])).reshape(1, k),
        phase=np.array([e.phase for e in entries], dtype=np.int64).reshape(1, k),
        s=np.array([e.s for e in entries], dtype=float).reshape(1, k),
        speed=np.array([e.speed for e in entries], dtype=float).reshape(1, k),
        formed=np.array([e.formed for e in entries], dtype=bool).reshape(1, k),
    )
    res = vehicle_step(
        Egos(own_pos[None, :2], base_vel[None, :], np.array([vehicle])),
        heard,
        np.array([n_live]),
        memory,
        Transit(PATH, TRANSIT_SPEED, TRANSIT_ACCEL),
        PARAMS,
        DT,
        s_lead=DT,  # the daemon publishes right after its update: its s is for its next tick
        extrapolate=extrapolate,
    )
    return res.velocity[0], res.memory, [int(res.law.pred_id[0]), int(res.law.succ_id[0])]


def _swarm(rng: np.random.Generator, t: float, centre: np.ndarray, phase: int) -> list[Msg]:
    """Four neighbours near their ring slots, heard 0–0.4 s ago, some ahead on the path."""
    out = []
    for i, vid in enumerate((1, 2, 4, 5)):
        a = 2 * np.pi * (i + 1) / 5 + rng.normal(0, 0.05)
        pos = centre + 150.0 * np.array([np.cos(a), np.sin(a)]) + rng.normal(0, 1.0, 2)
        out.append(
            Msg(
                vehicle=vid,
                pos=np.array([*pos, -30.0]),
                vel=np.array([*rng.normal(0, 0.5, 2), 0.0]),
                phase=phase if i != 2 else int(Phase.FORM),
                s=float(rng.uniform(0.0, 3.0)) + 0.4 * t,
                speed=float(rng.uniform(0.0, 1.0)),
                formed=bool(rng.random() < 0.9),
                received=t - float(rng.uniform(0.0, 0.4)),
            )
        )
    return out


@pytest.mark.parametrize("extrapolate", [True, False])
@pytest.mark.parametrize("heard_phase", [int(Phase.FORM), int(Phase.TRANSIT)])
def test_daemon_tick_matches_the_old_daemon_glue(extrapolate: bool, heard_phase: int) -> None:
    rng = np.random.default_rng(7)
    own = np.array([150.0, 3.0, -28.0])
    base = np.zeros(2)
    old = DaemonMemory(LawState.initial(1), int(Phase.FORM), 0.0, 0.0)
    new = Memory.initial(1)
    moved = False
    for tick in range(60):
        now = 100.0 + tick * DT
        entries = _swarm(rng, tick * DT, PATH.point(np.array(old.s)), heard_phase)
        entries = entries[: 4 - (tick // 20)]  # vehicles leave: 4, 3, then 2 heard
        n_live = len(entries) + 1
        v_old, old, links_old = _old_fly(own, base, 3, entries, n_live, old, now, extrapolate)
        v_new, new, links_new = _daemon_call(own, base, 3, entries, n_live, new, now, extrapolate)
        assert np.array_equal(v_old, v_new)
        assert links_old == links_new
        assert (new.phase[0], new.s[0], new.speed[0]) == (old.phase, old.s, old.centre_speed)
        for f in ("alpha", "beta", "formed"):
            assert np.array_equal(getattr(new.law, f), getattr(old.law_state, f))
        own = own + np.array([*v_new, 0.0]) * DT
        base = v_new
        moved |= old.s > 0.0
    assert moved == (heard_phase == Phase.TRANSIT)  # the progress path was exercised


@pytest.mark.parametrize(("s_lead", "over"), [(0.0, 0.6), (0.1, 0.5)])
def test_a_heard_s_is_carried_to_the_instant_the_computed_s_stands_for(
    s_lead: float, over: float
) -> None:
    """Heard s stands for its state instant + s_lead; the computed s for this tick + dt. It is
    carried over that time as far as the sender braking at 0.5 m/s² would go; the speed is the
    least it can have now (2 − 0.5·over)."""
    least = 2.0 - 0.5 * over
    expected = 10.0 + 0.5 * (2.0 + least) * over  # as far as braking from 2 m/s takes it
    heard = Heard(
        pos=np.array([[[150.0, 0.0]]]),
        vel=np.zeros((1, 1, 2)),
        ids=np.array([[1]]),
        valid=np.array([[True]]),
        age=np.array([[0.5]]),
        phase=np.array([[int(Phase.TRANSIT)]]),
        s=np.array([[10.0]]),
        speed=np.array([[2.0]]),
        formed=np.array([[True]]),
    )
    res = vehicle_step(
        Egos(np.array([[-150.0, 0.0]]), np.zeros((1, 2)), np.array([0])),
        heard,
        np.array([2]),
        Memory.initial(1),
        Transit(Path(np.array([[0.0, 0.0], [1000.0, 0.0]])), 2.0, 0.5),
        PARAMS,
        0.1,
        s_lead=s_lead,
        extrapolate=True,
    )
    assert res.memory.phase[0] == Phase.TRANSIT
    assert res.memory.s[0] == pytest.approx(expected)
    assert res.memory.speed[0] == pytest.approx(least)


def test_an_unheard_or_invalid_link_maps_to_no_slot() -> None:
    heard = Heard(
        pos=np.array([[[150.0, 0.0], [0.0, 150.0]]]),
        vel=np.zeros((1, 2, 2)),
        ids=np.array([[4, 9]]),
        valid=np.array([[True, False]]),
        age=np.zeros((1, 2)),
        phase=np.zeros((1, 2), dtype=np.int64),
        s=np.zeros((1, 2)),
        speed=np.zeros((1, 2)),
        formed=np.zeros((1, 2), dtype=bool),
    )
    res = vehicle_step(
        Egos(np.array([[-150.0, 0.0]]), np.zeros((1, 2)), np.array([0])),
        heard,
        np.array([3]),
        Memory.initial(1),
        Transit(PATH, 2.0, 0.5),
        PARAMS,
        DT,
        s_lead=DT,
        extrapolate=False,
    )
    assert res.law.n_used[0] == 1  # the invalid slot is never used
    assert {int(res.law.pred_id[0]), int(res.law.succ_id[0])} <= {4, -1}


@pytest.mark.parametrize("pos_down", [0.0, -10.0, -29.0, -30.0, -31.5, -80.0, float("nan")])
def test_altitude_hold_is_the_daemons_rule(pos_down: float) -> None:
    formation_altitude, climb_speed = 30.0, 2.0
    alt_err = formation_altitude + float(pos_down)
    old = float(np.clip(-0.8 * alt_err, -climb_speed, climb_speed))
    new = altitude_hold(formation_altitude, pos_down, climb_speed)
    assert new == old or (np.isnan(new) and np.isnan(old))
