"""``swarm report`` on a recording cut short, edited or made up: "not a usable recording"
(exit 2), never a traceback. Found by mutating a recording's files at random: a sensed.csv
cut inside its header raised IndexError, a garbage row in events.csv a numpy type error,
a vehicle column that was not a number a TypeError, and a meta value of the wrong type
(``radius_m: null``, ``final_status: 5``, ``v_max_mps: "x"``) a TypeError or
AttributeError from inside the metrics."""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from companion.bus.codec import StateMsg
from companion.bus.vocabulary import Status
from companion.config import CompanionConfig
from swarm_tools.fleet.recording import Recorder, load, meta_for
from swarm_tools.fleet.report import main as report
from swarm_tools.fleet.watcher import Heard
from swarm_tools.formation_sim.config import Thresholds
from tests.unit.test_recording_full_disk import FakeWatcher


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short recording of four vehicles on a ring, forming then in transit."""
    folder = tmp_path_factory.mktemp("flight")
    cfg = CompanionConfig()
    w = FakeWatcher()
    rec = Recorder(w, folder, meta_for("s", 4, cfg.law, cfg.mission, Thresholds(), 10.0))  # type: ignore[arg-type]
    t0 = time.monotonic()
    for k in range(60):
        state = "transit" if k > 20 else "form"
        w.statuses = {v: Status(vehicle=v, state=state, s=0.1 * k) for v in range(4)}
        w.latest = {
            v: Heard(
                StateMsg(
                    v,
                    1,
                    k + 1,
                    0.0,
                    (20 * math.cos(1.57 * v), 20 * math.sin(1.57 * v), -10.0),
                    (1.0, 0.0, 0.0),
                    0.1 * k,
                    1.0,
                    0,
                    1,
                    3,
                ),
                t0 + 0.1 * k,
            )
            for v in range(4)
        }
        rec.sample()
    rec.mark_end()
    rec.close()
    return folder


def _meta(key: str, value: object) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        meta = json.loads((folder / "meta.json").read_text())
        meta[key] = value
        (folder / "meta.json").write_text(json.dumps(meta))

    return edit


def _write(name: str, text: Callable[[str], str]) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        (folder / name).write_text(text((folder / name).read_text()))

    return edit


EDITS = {
    "sensed.csv a blank line": _write("sensed.csv", lambda t: "\n"),
    "a garbage row in events.csv": _write("events.csv", lambda t: t + "\x00\x01,,,\n"),
    "a vehicle that is not a number": _write("events.csv", lambda t: t + "1.0,x,form,\n"),
    "a time that is not finite": _write("states.csv", lambda t: t.replace("\n0", "\ninf", 1)),
    "radius_m null": _meta("radius_m", None),
    "final_status a number": _meta("final_status", 5),
    "a final status phase as text": _meta("final_status", {"1": {"phase": "arrived"}}),
    "v_max_mps text": _meta("v_max_mps", "x"),
    "safety_distance_m a list": _meta("safety_distance_m", []),
    "an outcome without its verdict": _meta("outcome", {"reason": "x"}),
    "an outcome's reason a number": _meta("outcome", {"success": True, "reason": 5}),
}


@pytest.mark.parametrize("edit", list(EDITS), ids=list(EDITS))
def test_a_bad_recording_is_not_usable_never_a_traceback(
    flight: Path, tmp_path: Path, edit: str, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "rec"
    shutil.copytree(flight, folder)
    EDITS[edit](folder)
    assert report(str(folder), str(tmp_path / "out"), False) == 2
    assert "not a usable recording" in capsys.readouterr().err


def test_the_recording_unedited_or_its_sensed_file_cut_in_the_header_is_reported(
    flight: Path, tmp_path: Path
) -> None:
    """A sensed.csv cut inside its header (the recorder killed before its first flush) is an
    empty table: the flight is still reported (before: an IndexError traceback)."""
    assert report(str(flight), str(tmp_path / "out"), False) in (0, 1)
    assert (tmp_path / "out" / "report.md").exists()
    folder = tmp_path / "cut"
    shutil.copytree(flight, folder)
    _write("sensed.csv", lambda t: t[:3])(folder)
    assert report(str(folder), str(tmp_path / "out2"), False) in (0, 1)


def test_a_recorder_killed_while_it_rewrites_meta_json_leaves_the_recording_usable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """meta.json is written at the start and rewritten at the end; a launcher killed inside
    the rewrite (found 2026-12-17 with a SIGKILLed `swarm fleet`: a cut meta.json made the
    whole flight "not a usable recording") keeps the meta.json written before."""
    cfg = CompanionConfig()
    w = FakeWatcher()
    rec = Recorder(w, tmp_path, meta_for("s", 4, cfg.law, cfg.mission, Thresholds(), 10.0))  # type: ignore[arg-type]
    w.statuses = {0: Status(vehicle=0, state="form", s=0.0)}
    w.latest = {
        0: Heard(
            StateMsg(0, 1, 1, 0.0, (20.0, 0.0, -10.0), (1.0, 0.0, 0.0), 0.0, 1.0, 0, 1, 3),
            time.monotonic(),
        )
    }
    rec.sample()
    real = Path.write_text

    def killed_halfway(self: Path, data: str, *args: Any, **kwargs: Any) -> int:
        real(self, data[: len(data) // 2], *args, **kwargs)
        raise OSError("killed")  # the process died here: the rest is never written

    monkeypatch.setattr(Path, "write_text", killed_halfway)
    rec.mark_end()
    rec.close()
    monkeypatch.undo()
    recording = load(tmp_path)  # the meta.json of the start, whole
    assert recording.meta["swarm"] == "s" and "ended_t" not in recording.meta


def test_a_cut_meta_json_is_named(tmp_path: Path, flight: Path) -> None:
    folder = tmp_path / "rec"
    shutil.copytree(flight, folder)
    _write("meta.json", lambda t: t[: len(t) // 2])(folder)
    with pytest.raises(ValueError, match=r"meta\.json"):
        load(folder)


def _without(key: str) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        meta = json.loads((folder / "meta.json").read_text())
        meta.pop(key, None)
        (folder / "meta.json").write_text(json.dumps(meta))

    return edit


def test_the_report_says_how_the_flight_ended_and_when_it_was_cut_short(
    flight: Path, tmp_path: Path
) -> None:
    """A recording whose launcher was killed has no end mark: the report said nothing of it
    (its figures simply stopped). Now it warns, and a finished one says the launcher's
    outcome (a reason with a table's bar or a line break stays one cell)."""
    done = tmp_path / "done"
    shutil.copytree(flight, done)
    outcome = {"success": False, "reason": "time limit | 150\ns", "interrupted": False}
    _meta("outcome", outcome)(done)
    report(str(done), str(tmp_path / "out_done"), False)
    text = (tmp_path / "out_done" / "report.md").read_text()
    assert "| the launcher's outcome | failed: time limit \\| 150 s |" in text
    assert "no end mark" not in text
    cut = tmp_path / "cut"
    shutil.copytree(flight, cut)
    _without("ended_t")(cut)
    report(str(cut), str(tmp_path / "out_cut"), False)
    text = (tmp_path / "out_cut" / "report.md").read_text()
    assert "**The recording has no end mark" in text
    assert "| the launcher's outcome | not recorded |" in text
