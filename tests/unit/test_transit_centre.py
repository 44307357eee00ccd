"""A transit claim's circle centre found as floats is the point numpy's form gives, bit for
bit (the plausibility check looks it up for every neighbour state in transit)."""

from __future__ import annotations

import numpy as np

from companion.mission.path import Path, line_path, sine_path
from companion.plausibility import Limits


def _paths() -> list[Path]:
    return [
        line_path((0.0, 0.0), (300.0, 0.0), 10.0),
        sine_path((0.0, 0.0), 300.0, 20.0, 100.0, 5.0),
        Path(np.array([[1.0, 2.0], [1.0, 2.0], [5.0, 2.0]])),  # a zero-length segment
        Path(np.array([[3.0, 4.0]])),  # one point: numpy's form
    ]


def test_one_centre_as_floats_is_the_point_an_array_gives() -> None:
    rng = np.random.default_rng(14)
    for path in _paths():
        limits = Limits(v_max=4.0, vehicle_speed=10.0, transit_speed=1.0, radius=15.0,
                        path=path, area_margin=50.0)  # fmt: skip
        length = path.length
        values: list[float] = [0.0, -0.0, -1.0, length, length + 3.0, 1e-300]
        values += [c + d for c in path.cumulative.tolist() for d in (0.0, -1e-10, 1e-10)]
        values += rng.uniform(-10.0, length + 10.0, 300).tolist()
        for s in [*values, 3, 0, np.float64(2.5)]:
            want = path.point(np.array([s, s]))[0]  # numpy's own form (an array of two)
            assert path.point(np.array([s]))[0].tobytes() == want.tobytes()
            got = np.asarray(limits.centre_of(s), dtype=np.float64)  # type: ignore[arg-type]
            assert got.tobytes() == want.tobytes(), (s, got, want)
