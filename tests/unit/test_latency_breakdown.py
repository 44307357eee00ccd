"""The latency benchmark's per-event chain: report, A's publish, B's look, hold, tick."""

from __future__ import annotations

from typing import Any

import pytest

from swarm_tools.bench.latency_breakdown import breakdown, detections, summary, table


def _tick(t: float, cmd: float, early: str | None = None, urgent: Any = None) -> dict[str, Any]:
    return {"t": t, "dur_ms": 2.0, "cmd_law": [cmd, 0.0, 0.0], "early": early, "urgent": urgent}


def test_an_early_tick_on_a_judged_state_splits_into_its_links() -> None:
    ticks = [_tick(0.0, 0.0), _tick(0.05, 0.0), _tick(0.071, 0.5, "departed", [0.062, 0.066, 0])]
    (j,) = detections([0.051], ticks, 0.02)
    assert j == 2
    row = breakdown(0.051, [0.04, 0.06, 0.1], ticks, j)
    assert row["kind"] == "early" and row["judged"]
    assert row["report"] == pytest.approx(9.0)  # the first report after the move
    assert row["a"] == pytest.approx(2.0) and row["look"] == pytest.approx(4.0)
    assert row["hold"] == pytest.approx(5.0) and row["tick"] == pytest.approx(2.0)
    parts = row["report"] + row["a"] + row["look"] + row["hold"] + row["tick"]
    assert parts == pytest.approx(row["total"])


def test_a_periodic_tick_without_a_judgement_waits() -> None:
    ticks = [_tick(0.0, 0.0, "departed"), _tick(0.05, 0.0), _tick(0.1, 0.5)]
    row = breakdown(0.051, [0.06], ticks, 2)
    assert row["kind"] == "periodic" and not row["judged"]
    assert row["wait"] == pytest.approx(40.0) and not row["after_early"]
    row = breakdown(0.051, [0.06], [ticks[0], ticks[2]], 1)
    assert row["after_early"]  # the tick before was early: no look in this period


def test_an_urgent_record_older_than_the_report_is_not_this_events() -> None:
    ticks = [_tick(0.0, 0.0), _tick(0.071, 0.5, "departed", [0.03, 0.035, 0])]
    row = breakdown(0.051, [0.06], ticks, 1)
    assert not row["judged"] and "look" not in row


def test_no_change_no_detection_and_the_summary_names_the_tail() -> None:
    ticks = [_tick(0.0, 0.0), _tick(0.05, 0.0), _tick(0.1, 0.0)]
    assert detections([0.01], ticks, 0.02) == [None]
    rows = [
        {"t0": 0.0, "kind": "early", "total": 30.0, "report": 20.0, "tick": 2.0, "judged": True},
        {"t0": 1.0, "kind": "periodic", "total": 70.0, "report": 50.0, "wait": 18.0,
         "tick": 2.0, "judged": False, "after_early": False},
    ]  # fmt: skip
    s = summary(rows, [0.0, 0.04, 0.1])
    assert s["total"]["max"] == 70.0 and s["report"]["n"] == 2
    assert s["kinds"] == {"early": 1, "periodic_judged": 0, "periodic_after_early": 0,
                          "periodic_other": 1}  # fmt: skip
    assert s["report_interval_ms"]["max"] == pytest.approx(60.0)
    assert s["tail"][0]["total"] == 70.0
    assert any("slow: 70.0 ms (periodic)" in line for line in table(s))
