"""A vehicle's free text cannot make a recording unreadable: ``swarm report`` reads the CSV
files by splitting on commas and lines, so one status whose state held a comma, or whose
reason held a line break or quotes, once failed the whole flight's report ("not a usable
recording"). A vehicle may say anything in its own status (plain mode: anyone)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from companion.bus.codec import StateMsg
from companion.bus.vocabulary import Status
from swarm_tools.fleet.recording import Recorder, load
from swarm_tools.fleet.watcher import Heard
from tests.unit.test_recording_full_disk import FakeWatcher


@pytest.mark.parametrize(
    ("state", "reason"),
    [("a,b", "x"), ("transit", "line 1\nline 2"), ('q"uote', "r"), ("transit", 'a"b,c\r\n\x1b[2J')],
)
def test_hostile_status_text_leaves_the_recording_readable(
    tmp_path: Path, state: str, reason: str
) -> None:
    w = FakeWatcher()
    rec = Recorder(w, tmp_path, {"swarm": "s"})  # type: ignore[arg-type]
    for seq in (1, 2, 3):
        w.statuses = {1: Status(vehicle=1, state=state, reason=reason), 2: Status(2, "transit")}
        pos, vel = (1.0, 2.0, -8.0), (0.0, 0.0, 0.0)
        w.latest = {
            v: Heard(StateMsg(v, 1, seq, 0.0, pos, vel, 0.0, 0.0, 0, 0, 0), time.monotonic())
            for v in (1, 2)
        }
        rec.sample()
    rec.fault(time.monotonic(), 2, "died", 'exit 1, "signal"\n')
    rec.close()
    got = load(tmp_path)
    assert len(got.states) == 6 and len(got.events) == 3
    assert all("," not in str(x) and "\n" not in str(x) for x in got.events["reason"])
    assert set(got.states["state"]) == {state.replace(",", ";").replace('"', "'"), "transit"}
