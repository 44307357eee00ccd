"""A recording on a full disk (``/dev/full``: every write fails with ENOSPC) stops the
recording, never the flight: before, the launcher's first flush raised, and ``swarm fleet``
stopped every companion in the air."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from companion.bus.codec import StateMsg
from companion.bus.vocabulary import Status
from swarm_tools.fleet.recording import Recorder
from swarm_tools.fleet.sensed import Learnt
from swarm_tools.fleet.watcher import Heard

pytestmark = pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")


@dataclass
class FakeWatcher:
    latest: dict[int, Heard] = field(default_factory=dict)
    statuses: dict[int, Status] = field(default_factory=dict)
    sensed: list[Any] = field(default_factory=list)
    polls: int = 0

    def poll(self) -> list[Heard]:
        self.polls += 1
        return []

    def sensed_learnt(self) -> list[Learnt]:
        return []


def _heard(seq: int) -> Heard:
    msg = StateMsg(0, 7, seq, 0.0, (1.0, 2.0, -10.0), (0.0, 0.0, 0.0), 3.0, 1.0, 0, 1, 0)
    return Heard(msg, 100.0 + seq)


@pytest.mark.parametrize("full", ["states.csv", "events.csv", "meta.json"])
def test_a_full_disk_stops_the_recording_not_the_flight(tmp_path: Path, full: str) -> None:
    # meta.json is written beside it first (then renamed over it): that write fails
    written = "meta.json.part" if full == "meta.json" else full
    (tmp_path / written).symlink_to("/dev/full")
    w = FakeWatcher()
    rec = Recorder(w, tmp_path, {"swarm": "s"})  # type: ignore[arg-type]
    for seq in range(1, 6):
        w.latest[0] = _heard(seq)
        w.statuses = {0: Status(0, "transit" if seq < 3 else "hold")}
        rec.sample()  # never raises
        rec.fault(200.0, 0, "died", "killed by SIGKILL (-9)")
    rec.mark_end()
    rec.close()
    assert rec.failed is not None and "No space left" in rec.failed
    assert w.polls == 5  # the launcher still hears the swarm through the recorder's drain
    if full != "meta.json":  # what could be written says why the recording ended
        meta = json.loads((tmp_path / "meta.json").read_text())
        assert "No space left" in meta["failed"] and meta["rows"] == rec.rows < 5


def test_a_recording_that_can_be_written_says_nothing_failed(tmp_path: Path) -> None:
    w = FakeWatcher()
    rec = Recorder(w, tmp_path, {"swarm": "s"})  # type: ignore[arg-type]
    w.latest[0] = _heard(1)
    rec.sample()
    rec.close()
    assert rec.failed is None and "failed" not in json.loads((tmp_path / "meta.json").read_text())
    assert len((tmp_path / "states.csv").read_text().splitlines()) == 2


def test_a_recording_cut_short_mid_row_is_read_without_its_last_row(tmp_path: Path) -> None:
    """The disk filled in the middle of a row: the report reads what was written (before,
    genfromtxt refused the whole file: 'got 9 columns instead of 14', and no report)."""
    from swarm_tools.fleet.recording import load

    w = FakeWatcher()
    rec = Recorder(w, tmp_path, {"swarm": "s"})  # type: ignore[arg-type]
    for seq in range(1, 4):
        w.latest[0] = _heard(seq)
        w.statuses = {0: Status(0, "transit")}
        rec.sample()
    rec.close()
    states = tmp_path / "states.csv"
    whole = load(tmp_path).states
    states.write_text(states.read_text()[:-12])  # the last row cut short
    cut = load(tmp_path).states
    assert len(whole) == 3 and len(cut) == 2
    assert list(cut["seq"]) == [1, 2] and cut.dtype.names == whole.dtype.names
