"""One ego's progress in floats says bit for bit what the batched numpy form says."""

from __future__ import annotations

import numpy as np

from companion.mission.progress import ProgressInputs, advance_progress


def _inputs(rng: np.random.Generator, k: int, pace: bool) -> ProgressInputs:
    def pick(*values: float) -> np.ndarray:
        return rng.choice(np.array(values), size=(1, k))

    return ProgressInputs(
        phase=rng.integers(0, 3, size=1),
        s=rng.choice(np.array([0.0, 3.0, 99.5, 99.9995, 100.0, rng.uniform(0, 120)]), size=1),
        speed=rng.choice(np.array([0.0, 0.5, 3.0, rng.uniform(0, 4)]), size=1),
        formed=rng.random(1) < 0.6,
        nbr_phase=rng.integers(0, 3, size=(1, k)),
        nbr_s=np.where(rng.random((1, k)) < 0.2, 0.0, rng.uniform(0, 110, size=(1, k))),
        nbr_speed=np.where(rng.random((1, k)) < 0.3, pick(0.0, 3.0), rng.uniform(0, 4, (1, k))),
        nbr_age=np.where(rng.random((1, k)) < 0.2, pick(-0.01, 0.0), rng.uniform(0, 3, (1, k))),
        nbr_formed=rng.random((1, k)) < 0.7,
        nbr_valid=rng.random((1, k)) < 0.8,
        pred=rng.integers(-1, max(k, 1), size=1) if k else np.array([-1]),
        succ=rng.integers(-1, max(k, 1), size=1) if k else np.array([-1]),
        pace=rng.uniform(0, 1, size=1) if pace else None,
    )


def _twice(inp: ProgressInputs) -> ProgressInputs:
    """The same ego twice: the batched form (B = 2) computes it."""
    return ProgressInputs(**{
        name: None if value is None else np.concatenate([value, value])
        for name, value in vars(inp).items()
    })  # fmt: skip


def test_one_ego_in_floats_equals_the_batched_form() -> None:
    rng = np.random.default_rng(14)
    for case in range(3000):
        k = int(rng.integers(0, 6))
        inp = _inputs(rng, k, pace=case % 2 == 0)
        accel, dt = float(rng.choice([0.5, 1.0, 2.5])), float(rng.choice([0.05, 0.02, 0.1]))
        one = advance_progress(inp, 3.0, accel, dt, 100.0)
        batch = advance_progress(_twice(inp), 3.0, accel, dt, 100.0)
        for got, want in zip(one, batch, strict=True):
            assert got.shape == (1,) and got.dtype == want.dtype
            assert got.tobytes() == want[:1].tobytes(), (case, inp, one, batch)


def test_a_heard_nan_is_never_ahead_as_in_the_batched_form() -> None:
    rng = np.random.default_rng(3)
    inp = _inputs(rng, 3, pace=False)
    inp = ProgressInputs(**{**vars(inp), "phase": np.array([1]), "s": np.array([5.0]),
                            "nbr_phase": np.ones((1, 3), dtype=np.int64),
                            "nbr_valid": np.ones((1, 3), dtype=bool),
                            "nbr_s": np.array([[9.0, np.nan, 50.0]])})  # fmt: skip
    one = advance_progress(inp, 3.0, 1.0, 0.05, 100.0)
    batch = advance_progress(_twice(inp), 3.0, 1.0, 0.05, 100.0)
    assert [a.tobytes() for a in one] == [b[:1].tobytes() for b in batch]
    assert one[1][0] < 9.0  # not adopted: numpy's argmax stopped at the NaN
