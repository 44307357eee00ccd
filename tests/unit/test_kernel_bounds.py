"""The compiled kernels do not check their indices (numba's default): each entry called
from Python checks, once per call, that its arrays have the rows and columns it indexes
and that the indices it is given lie within them; a bad caller gets a ValueError, never a
read past an array's end."""

from __future__ import annotations

import numpy as np
import pytest

from companion.law.distributed import distributed_step
from companion.law.params import DistributedParams
from companion.law.progress_one import advance_one
from companion.law.safety_kernel import guard_and_caps
from companion.law.types import Egos, LawState, Neighbours, RingTarget

P = DistributedParams()


def _law(b: int = 2, k: int = 3, **short: int) -> None:
    """One step of ``b`` egos with ``k`` neighbour slots; ``short``: an input that has one
    row (``…_rows``) or one slot (``…_slots``) too few."""

    def rows(name: str, n: int) -> int:
        return n - short.get(f"{name}_rows", 0)

    def slots(name: str) -> int:
        return k - short.get(f"{name}_slots", 0)

    rng = np.random.default_rng(1)
    nbrs = Neighbours(
        rng.normal(size=(b, k, 2)) * 10.0,
        np.zeros((rows("nbr_vel", b), slots("nbr_vel"), 2)),
        np.arange(b * k).reshape(b, k) + 10,
        np.ones((b, slots("nbr_valid")), dtype=bool),
    )
    egos = Egos(rng.normal(size=(b, 2)), np.zeros((b, 2)), np.arange(b))
    target = RingTarget(np.zeros((rows("centre", b), 2)), np.zeros((b, 2)), np.full(b, 5))
    distributed_step(egos, nbrs, target, LawState.initial(rows("state", b)), P, 0.05)


def test_the_law_runs_on_arrays_that_agree() -> None:
    _law()
    _law(b=1, k=0)


SHORT = [
    {"nbr_vel_slots": 1}, {"nbr_vel_rows": 1}, {"nbr_valid_slots": 1}, {"centre_rows": 1},
    {"state_rows": 1},
]  # fmt: skip


@pytest.mark.parametrize("short", SHORT)
def test_the_law_refuses_arrays_of_different_counts(short: dict[str, int]) -> None:
    with pytest.raises(ValueError, match="law inputs"):
        _law(**short)


def _guard(k_ages: int = 2, m_margins: int = 1) -> None:
    guard_and_caps(
        1.0, 0.0, np.array([[3.0, 0.0, 0.0], [0.0, 3.0, 0.0]]), np.zeros(k_ages),
        np.array([[0.0, -3.0]]), np.zeros(m_margins), 5.0, 3.0, 5.0, 0.05, 0.1, 0.0, 0.0, 0.0,
    )  # fmt: skip


def test_the_guard_refuses_a_missing_age_or_margin() -> None:
    _guard()
    with pytest.raises(ValueError, match="guard"):
        _guard(k_ages=1)
    with pytest.raises(ValueError, match="guard"):
        _guard(m_margins=0)


def _progress(pred: int = 0, succ: int = 1, k: int = 2, s_slots: int = 2) -> None:
    advance_one(
        1, 10.0, 1.0, True, pred, succ, np.ones((1, k), dtype=bool), np.ones((1, k), dtype=bool),
        np.full((1, k), 2, dtype=np.int64), np.full((1, s_slots), 10.0), np.ones((1, k)),
        np.zeros((1, k)), 0.0, 3.0, 1.0, 0.05, 100.0, 1, 2, 3,
    )  # fmt: skip


def test_progress_refuses_an_index_beyond_the_neighbours() -> None:
    _progress()
    _progress(pred=-1, succ=-1)
    with pytest.raises(ValueError, match="progress"):
        _progress(pred=2)
    with pytest.raises(ValueError, match="progress"):
        _progress(succ=5)
    with pytest.raises(ValueError, match="progress"):
        _progress(s_slots=1)
