"""Chunks of the realism benchmark summarised together (``--merge``)."""

from __future__ import annotations

import json
from pathlib import Path

from swarm_tools.bench.realism_flights import merge

FIGURES = (
    "closest_airborne_m", "time_to_form_s", "arrival_time_s", "transit_stall_max_s",
    "transit_stall_good_ring_max_s", "transit_gap_cv_max",
)  # fmt: skip


def chunk(folder: Path, seeds: list[int], passes: list[bool], arrival: float | None) -> Path:
    rows = [
        {**dict.fromkeys(FIGURES, 1.0), "arrival_time_s": arrival, "seed": s, "passes": p}
        for s, p in zip(seeds, passes, strict=True)
    ]
    folder.mkdir()
    (folder / "realism_flights.json").write_text(json.dumps({"flights": rows}))
    return folder


def test_chunks_merge_into_one_summary_with_the_failed_seeds(tmp_path: Path) -> None:
    a = chunk(tmp_path / "a", [1, 2], [True, False], None)  # no arrival: JSON null
    b = chunk(tmp_path / "b", [3], [True], 80.0)
    summary = merge([a, b])["summary"]
    assert (summary["flights"], summary["passed"], summary["failed_seeds"]) == (3, 2, [2])
    assert summary["arrival_time_s"]["worst"] == 80.0  # the flights with no arrival are NaN
    assert summary["arrival_time_s"]["finite_fraction"] == 1 / 3
