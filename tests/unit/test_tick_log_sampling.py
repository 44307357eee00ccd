"""The tick log's sampling: every N-th tick, and every state change and early tick."""

from __future__ import annotations

import json
from pathlib import Path

from companion.config import CompanionConfig
from companion.tick_log import TickLog, TickRecord


def test_every_tick_by_default(tmp_path: Path) -> None:
    log = TickLog(str(tmp_path / "t.jsonl"))
    assert [log.due("form") for _ in range(5)] == [True] * 5


def test_every_nth_tick_plus_state_changes_and_early_ticks(tmp_path: Path) -> None:
    log = TickLog(str(tmp_path / "t.jsonl"), every=4)
    states = ["climb"] * 6 + ["form"] * 9
    early = {10}
    due = [k for k, st in enumerate(states) if log.due(st, k in early)]
    # 0: first tick (a change); 4; 6: entering form; 10: early; 14: four after it
    assert due == [0, 4, 6, 10, 14]


def test_no_file_no_tick_is_due() -> None:
    assert not TickLog(None, every=1).due("form")


def test_sampled_records_are_whole_lines(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    log = TickLog(str(path), every=3)
    for k in range(7):
        if log.due("form"):
            log.write(TickRecord(float(k), "form", 1, 0.0, 0.0, None))
    log.close()
    assert [json.loads(x)["t"] for x in path.read_text().splitlines()] == [0.0, 3.0, 6.0]


def test_config_default_keeps_every_tick() -> None:
    assert CompanionConfig().tick_log_every == 1
