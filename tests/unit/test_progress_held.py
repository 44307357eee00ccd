"""Why the centre stops in transit (`companion.flight.progress_held`), one reason each."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from companion.flight import Held, progress_held
from companion.law import DistributedParams, Egos
from companion.mission import Phase, line_path
from companion.mission.vehicle_step import Heard, Memory, Transit, vehicle_step

PATH = line_path((0.0, 0.0), (1000.0, 0.0), 10.0)
PARAMS = DistributedParams(radius=20.0, comm_range=200.0, safety_distance=3.0)
N = 4


def _slot(i: int, off: float = 0.0) -> np.ndarray:
    a = 2 * math.pi * i / N
    return np.array([(20.0 + off) * math.cos(a), (20.0 + off) * math.sin(a)])


def _held(formed: list[bool], own_off: float = 0.0, heard_ids: int = N - 1) -> Held | None:
    ids = np.arange(1, 1 + heard_ids)
    k = len(ids)
    heard = Heard(
        pos=np.array([_slot(int(i)) for i in ids]).reshape(1, k, 2),
        vel=np.zeros((1, k, 2)),
        ids=ids.reshape(1, k),
        valid=np.ones((1, k), dtype=bool),
        age=np.zeros((1, k)),
        phase=np.full((1, k), int(Phase.TRANSIT)),
        s=np.zeros((1, k)),
        speed=np.zeros((1, k)),
        formed=np.array(formed[:k], dtype=bool).reshape(1, k),
    )
    memory = Memory.initial(1)
    memory = replace(
        memory,
        phase=np.array([int(Phase.TRANSIT)]),
        law=replace(memory.law, formed=np.array([True])),
    )
    result = vehicle_step(
        Egos(_slot(0, own_off)[None], np.zeros((1, 2)), np.array([0])), heard,
        np.array([N]), memory, Transit(PATH, 2.0, 0.5), PARAMS, 0.05,
        s_lead=0.05, extrapolate=False,
    )  # fmt: skip
    return progress_held(result, heard)


def test_a_formed_neighbourhood_holds_nothing() -> None:
    assert _held([True, True, True]) is None


def test_each_reason_names_its_cause() -> None:
    # Vehicle 1 is our successor (counter-clockwise next), 3 our predecessor.
    assert _held([False, True, True]) == Held("successor 1 not formed")
    assert _held([True, True, False]) == Held("predecessor 3 not formed")
    assert _held([True, False, True]) is None  # vehicle 2 is no angular neighbour of ours
    held = _held([True, True, True], own_off=8.0)  # 8 m off the circle: past the release
    assert held is not None and held.why == "own view not formed"
    assert held.detail.startswith("radius error 8.00 m")
    assert str(held).startswith("own view not formed: radius error 8.00 m")
    assert _held([], heard_ids=0) == Held("no angular neighbour heard")
