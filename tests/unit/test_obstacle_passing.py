"""A vehicle an obstacle deflects never holds the swarm's progress (issue 15 §2, issue 11 §5):
the formed test leaves excused members out, and :func:`passing` says who is excused."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from companion.law import DistributedParams, Egos, LawState, Neighbours, RingTarget
from companion.law.distributed import distributed_step
from companion.mission.avoidance import obstacle_plan, passing
from companion.mission.obstacles import AvoidanceSpec, CircleObstacle
from companion.mission.path import line_path
from companion.mission.progress import Phase
from companion.mission.vehicle_step import Heard, Memory, Transit, vehicle_step

# The fleet's mission (config/fleet_obstacle.yaml): a 15 m ring of 10, a 1.5 m disc with a
# 2 m margin on a 50 m line.
PARAMS = DistributedParams(radius=15, comm_range=100, v_max=4, a_max=3, safety_distance=3)
PATH = line_path((8.0, 3.0), (58.0, 3.0), 10.0)
DISC = CircleObstacle(centre=(36.0, 3.0), radius=1.5, margin=2.0)
PLAN = obstacle_plan(PATH, [DISC], AvoidanceSpec(), 15.0)
N = 10


def _ring(centre: tuple[float, float], held: tuple[float, float] | None = None) -> np.ndarray:
    """Ten vehicles on their slots (vehicle k at bearing 2πk/10), vehicle 0 at ``held``."""
    a = 2 * np.pi * np.arange(N) / N
    pos = np.column_stack([centre[0] + 15 * np.cos(a), centre[1] + 15 * np.sin(a)])
    if held is not None:
        pos[0] = held
    return pos


def _formed(pos: np.ndarray, excused: np.ndarray | None, ego: int = 5) -> bool:
    """The formed test of ``ego`` (already formed) among the others, centre (0, 0)."""
    others = np.array([k for k in range(N) if k != ego])
    mine = None if excused is None else excused[[ego]]
    out = distributed_step(
        Egos(pos[None, ego], np.zeros((1, 2)), np.array([ego]), mine),
        Neighbours(
            pos[others][None], np.zeros((1, N - 1, 2)), others[None],
            np.ones((1, N - 1), dtype=bool), None, None,
            None if excused is None else excused[others][None],
        ),
        RingTarget(np.zeros((1, 2)), np.zeros((1, 2)), np.array([N])),
        LawState(np.zeros(1, np.int8), np.ones(1, np.int8), np.ones(1, bool), np.zeros((1, 2))),
        PARAMS,
        0.05,
    )  # fmt: skip
    return bool(out.state.formed[0])


def test_an_excused_member_is_left_out_of_the_formed_test() -> None:
    """Vehicle 0 held 4 m aside of its slot: every view unformed (gap error ≈ 0.4, past the
    0.1 release), unless it is excused; its two gaps then count as one of two slots."""
    held = _ring((0.0, 0.0), (15.0, 4.0))
    excused = np.zeros(N, dtype=bool)
    assert _formed(_ring((0.0, 0.0)), None)
    assert not _formed(held, None)
    assert not _formed(held, excused)
    excused[0] = True
    assert _formed(held, excused)
    excused[:] = False
    excused[3] = True  # the wrong member excused: the bad gaps stay in the test
    assert not _formed(held, excused)


def test_an_excused_ego_leaves_its_own_errors_out() -> None:
    pos = _ring((0.0, 0.0), (15.0, 4.0))
    excused = np.zeros(N, dtype=bool)
    assert not _formed(pos, excused, ego=0)
    excused[0] = True
    assert _formed(pos, excused, ego=0)


def test_passing_is_near_a_margin_and_deflected() -> None:
    assert PLAN is not None
    z = np.zeros((1, 2))

    def at(pos: tuple[float, float], slot: tuple[float, float], ahead: tuple = (0, 0)) -> bool:
        return bool(passing(PLAN, np.array([pos]), np.array([slot]), np.array([ahead]))[0])

    assert at((36.0, 10.0), (36.0, 10.0))  # 3.5 m outside the margin: always excused
    assert not at((36.0, 14.5), (36.0, 14.5))  # 8 m out, on its slot, nothing in the way
    assert at((36.0, 14.5), (33.0, 14.5))  # 8 m out and 3 m off its slot
    assert not at((36.0, 14.5), (36.2, 14.5))  # off by less than the excuse offset
    assert at((26.0, 3.0), (26.0, 3.0), (20.0, 0.0))  # the disc in the way to its slot ahead
    assert not at((26.0, 3.0), (26.0, 3.0), (0.0, 10.0))
    assert not at((80.0, 40.0), (70.0, 40.0))  # far from every margin
    assert not passing(PLAN, np.full((1, 2), math.nan), z, z)[0]


def _transit_step(
    pos: np.ndarray, s: float, formed: bool
) -> Callable[[object], tuple[bool, float]]:
    """Vehicle 5's transit step at arc ``s`` hearing all others at ``pos`` (claiming
    ``formed``), for a given obstacle plan: (its view formed, the centre's new speed)."""
    ego, others = 5, np.array([k for k in range(N) if k != 5])
    heard = Heard(
        pos=pos[others][None], vel=np.zeros((1, N - 1, 2)), ids=others[None],
        valid=np.ones((1, N - 1), dtype=bool), age=np.full((1, N - 1), 0.05),
        phase=np.full((1, N - 1), int(Phase.TRANSIT)), s=np.full((1, N - 1), s),
        speed=np.zeros((1, N - 1)), formed=np.full((1, N - 1), formed),
    )  # fmt: skip
    base = Memory.initial(1)
    memory = Memory(base.law, np.array([int(Phase.TRANSIT)]), np.array([s]), np.zeros(1))

    def step(plan: object) -> tuple[bool, float]:
        out = vehicle_step(
            Egos(pos[None, ego], np.zeros((1, 2)), np.array([ego])), heard, np.array([N]),
            memory, Transit(PATH, 2.0, 0.5, plan), PARAMS, 0.05,  # type: ignore[arg-type]
            s_lead=0.05, extrapolate=True,
        )  # fmt: skip
        return bool(out.law.state.formed[0]), float(out.memory.speed[0])

    return step


def test_a_slot_inside_the_margin_no_longer_holds_the_centre() -> None:
    """The fleet's stall (2026-12-16): the centre stood at s = 12.4 m, the front slot 0.6 m
    from the disc's centre, its vehicle held 1.5 m outside the margin. The view at the back
    of the ring was unformed for 70 s; with the deflected vehicle excused it is formed and
    the centre moves on."""
    s = 12.4
    centre = (8.0 + s, 3.0)
    pos = _ring(centre, (35.4, 8.0))
    step = _transit_step(pos, s, formed=True)

    assert step(None) == (False, 0.0)  # without the map nobody is excused: held
    formed, speed = step(PLAN)
    assert formed and speed == pytest.approx(0.5 * 0.05)


def test_an_unformed_ring_at_a_margin_creeps_on_instead_of_stopping() -> None:
    """50 vehicles stood for good 154 m from the disc on the line (obstacles bench, seed 0,
    2026-12-16): bunched at the margin's sides, the ring's spacing error spread beyond the
    excused, no view formed, the centre stopped. In transit, while an obstacle deflects a
    vehicle of the view, the centre slows (ring_pace, at least ``passing_pace``) instead;
    an unformed ring with nobody deflected still stops, and ``passing_pace: 0`` restores
    the stop."""
    s = 12.4
    centre = (8.0 + s, 3.0)
    pos = _ring(centre, (35.4, 8.0))  # vehicle 0 held 1.5 m outside the disc's margin
    a = 2 * np.pi * 3 / N + 0.25  # vehicle 3 far off its slot: no view can be formed
    pos[3] = (centre[0] + 15 * np.cos(a), centre[1] + 15 * np.sin(a))
    step = _transit_step(pos, s, formed=False)

    far = obstacle_plan(PATH, [DISC.model_copy(update={"centre": (36.0, 80.0)})],
                        AvoidanceSpec(), 15.0)  # fmt: skip
    stop = obstacle_plan(PATH, [DISC], AvoidanceSpec(passing_pace=0.0), 15.0)
    assert step(None) == (False, 0.0)
    assert step(far) == (False, 0.0)  # nobody deflected: the unformed ring holds the centre
    assert step(stop) == (False, 0.0)
    formed, speed = step(PLAN)
    assert not formed and speed == pytest.approx(0.5 * 0.05)  # on at the accel limit
