"""The offline simulator's spatial index gives the all-pairs result, bit for bit."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.law.ring import TWO_PI, counter_clockwise_order, ranks_with_unheard
from companion.mission.progress import Phase
from swarm_tools.formation_sim.comms import Published
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import run
from swarm_tools.formation_sim.neighbourhood import leaders, slots


def _greedy(gaps: np.ndarray, n_unheard: int) -> np.ndarray:
    """The placement of unheard vehicles one at a time, as the law defines it."""
    unheard = np.zeros(gaps.size, dtype=np.int64)
    for _ in range(n_unheard):
        unheard[int(np.argmax(gaps / (1 + unheard)))] += 1  # argmax: the first of equals
    return unheard


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.integers(-30, 30), max_size=25),
    st.integers(0, 600),
)
def test_the_quick_placement_of_unheard_vehicles_is_the_greedy_one(
    tenths: list[int], extra: int
) -> None:
    bearings = np.asarray(tenths, dtype=np.float64) / 10.0  # coarse: many equal gaps
    m = bearings.size
    order, ccw = counter_clockwise_order(0.05, 99, bearings, np.arange(m))
    _, gaps, unheard, _ = ranks_with_unheard(order, ccw, m + 1 + extra)
    assert np.array_equal(unheard, _greedy(gaps, extra))
    assert math.isclose(gaps.sum(), TWO_PI)


def test_slots_are_the_senders_in_range_in_id_order_plus_the_leaders() -> None:
    at = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 30.0], [500.0, 0.0], [11.0, 0.0]])
    fresh = np.array([True, True, True, True, False])
    ids = slots(at[:2], np.array([0, 1]), at, fresh, 20.0, np.array([3], dtype=np.int64))
    assert ids.tolist() == [[1, 3], [0, 3]]  # 2 too far, 4 not fresh, never oneself


def test_the_leaders_are_the_first_of_the_furthest_and_the_next() -> None:
    n = 5
    state = Published(
        np.zeros((n, 2)),
        np.zeros((n, 2)),
        np.full(n, int(Phase.TRANSIT), dtype=np.int64),
        np.array([5.0, 9.0, 7.0, 9.0, 1.0]),
        np.zeros(n),
        np.zeros(n, dtype=bool),
    )
    fresh = np.ones(n, dtype=bool)
    assert leaders(state, np.zeros(n), fresh, 1.0).tolist() == [1, 3]
    fresh[3] = False
    assert leaders(state, np.zeros(n), fresh, 1.0).tolist() == [1, 2]


def test_the_index_flies_the_all_pairs_run_bit_for_bit() -> None:
    cfg = FormationSimConfig.model_validate(
        {
            "n": 25,
            "dt": 1.0,
            "max_time": 400,
            # Rc well below the swarm's extent: the index leaves most senders out.
            "distributed": {"radius": 60, "comm_range": 40, "safety_distance": 3},
            "comms": {"update_rate": 1.0, "update_jitter": 0.2},
            "start": {"size": 120},
            "missions": {
                "line": {
                    "path": {"kind": "line", "start": [0, 0], "end": [300, 0], "spacing": 20},
                    "transit_speed": 2.0,
                }
            },
        }
    )
    mission = cfg.missions["line"]
    a = run(cfg, "line", mission, seed=3)
    b = run(cfg, "line", mission, seed=3, all_pairs=True)
    assert (a.phase[-1] >= Phase.TRANSIT).any()  # progress was exercised too
    for got, want in ((a.pos, b.pos), (a.vel, b.vel), (a.s, b.s), (a.phase, b.phase)):
        assert np.array_equal(got, want)


def test_slots_with_nobody_fresh_yet() -> None:
    """The first step with a comms delay: nothing heard yet, no extras (it raised)."""
    at = np.array([[0.0, 0.0], [5.0, 0.0]])
    ids = slots(at, np.array([0, 1]), at, np.zeros(2, dtype=bool), 20.0, np.zeros(0, np.int64))
    assert ids.shape == (2, 0)
