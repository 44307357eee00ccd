"""What a user sees of Zenoh session re-opens: the recorder's ``zenoh_reopen`` events (one
per re-open a vehicle's status newly counts) and the flight report's table of them."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.bus.vocabulary import Status
from swarm_tools.fleet import report
from swarm_tools.fleet.recording import MAX_REOPEN_ROWS, REOPEN_EVENT, Recorder, load
from swarm_tools.fleet.sensed import Learnt
from swarm_tools.fleet.watcher import Heard


@dataclass
class FakeWatcher:
    latest: dict[int, Heard] = field(default_factory=dict)
    statuses: dict[int, Status] = field(default_factory=dict)
    sensed: list[Any] = field(default_factory=list)

    def poll(self) -> list[Heard]:
        return []

    def sensed_learnt(self) -> list[Learnt]:
        return []


def _events(folder: Path) -> list[list[str]]:
    lines = (folder / "events.csv").read_text().splitlines()[1:]
    return [line.split(",") for line in lines]


def _record(folder: Path, counts: list[dict[int, int]]) -> None:
    w = FakeWatcher()
    rec = Recorder(w, folder, {"swarm": "s"})  # type: ignore[arg-type]
    for by_vehicle in counts:
        w.statuses = {v: Status(v, "transit", zenoh_reopens=n) for v, n in by_vehicle.items()}
        rec.sample()
    rec.mark_end()
    rec.close()


def test_the_recorder_writes_one_event_per_reopen_a_status_newly_counts(tmp_path: Path) -> None:
    _record(tmp_path, [
        {1: 0, 2: 4},  # 2's first status: its 4 happened before we heard it
        {1: 0, 2: 4},
        {1: 2, 2: 5},  # 1 re-opened twice since the last status, 2 once
        {1: 2, 2: 1},  # 2's count fell: its daemon restarted and re-opened once since
        {1: 2, 2: 10**9},  # a made-up count: a bounded number of rows
    ])  # fmt: skip
    rows = [r for r in _events(tmp_path) if r[2] == REOPEN_EVENT]
    assert [(r[1], r[3]) for r in rows[:4]] == [
        ("1", "1 since its daemon started"), ("1", "2 since its daemon started"),
        ("2", "5 since its daemon started"), ("2", "1 since its daemon started"),
    ]  # fmt: skip
    assert len(rows) == 4 + MAX_REOPEN_ROWS
    assert [r[2] for r in _events(tmp_path)][:2] == ["transit", "transit"]  # state changes


def test_the_report_lists_each_vehicles_reopens_and_when(tmp_path: Path) -> None:
    _record(tmp_path / "a", [{1: 0, 2: 3}, {1: 1, 2: 3}, {1: 1, 2: 3}])
    meta = json.loads((tmp_path / "a" / "meta.json").read_text())
    (tmp_path / "a" / "states.csv").write_text("t,vehicle\n0.0,1\n")
    rec = load(tmp_path / "a")
    assert meta["final_status"]["2"]["zenoh_reopens"] == 3
    rows = report.zenoh_reopens(rec)
    assert [(r["vehicle"], r["count"], len(r["at_s"])) for r in rows] == [(1, 1, 1), (2, 3, 0)]
    text = "\n".join(report._reopens_section(rows))
    assert text.startswith("## Zenoh session re-opens")
    assert f"| 1 | 1 | {rows[0]['at_s'][0]:.1f} |" in text
    assert "| 2 | 3 | before its first status |" in text
    assert "None" in report._reopens_section([])[2]
