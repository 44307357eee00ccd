"""The command gate across a companion restart: the ids obeyed are kept on disk
(``companion/obeyed_log.py``), so a command recorded before the restart and replayed within
its validity after it is refused; one the former process never obeyed is obeyed."""

from __future__ import annotations

import logging
import os
import stat
from pathlib import Path

import pytest

from companion.config import CompanionConfig
from companion.obeyed_log import ObeyedLog
from companion.observe import CAPACITY, CommandGate
from companion.state_dir import OBEYED, state_dir
from tests.unit.test_command_gate_clocks import Clocks, _cmd


def _daemon_gate(path: Path | None, c: Clocks, capacity: int = CAPACITY) -> CommandGate:
    """What ``companion.runtime.build_companion`` makes for one process."""
    log = ObeyedLog(path, capacity)
    return CommandGate(c.wall, capacity, clock=c.mono, known=log.load(), remember=log.add)


@pytest.mark.parametrize("kept", [True, False], ids=["on-disk", "in-memory"])
def test_a_command_obeyed_before_a_restart_is_not_obeyed_again_after_it(
    tmp_path: Path, kept: bool
) -> None:
    path = tmp_path / OBEYED if kept else None
    c = Clocks()
    before = _daemon_gate(path, c)
    land = _cmd("18c2a0f1e2d3c4b5", c.wall_s + 10.0)
    assert before.refusal(land) is None
    c.wait(3.0)  # killed and restarted by its supervisor; the recording replayed at once
    after = _daemon_gate(path, c)
    assert after.refusal(land) == ("replayed" if kept else None)


def test_a_command_the_former_process_never_obeyed_is_obeyed_when_repeated(
    tmp_path: Path,
) -> None:
    c = Clocks()
    before = _daemon_gate(tmp_path / OBEYED, c)
    assert before.refusal(_cmd("a1", c.wall_s + 10.0)) is None
    start = _cmd(
        "a2",
        c.wall_s + 10.0,
    )  # sent while the daemon restarted
    c.wait(2.0)
    after = _daemon_gate(tmp_path / OBEYED, c)
    assert after.refusal(start) is None  # the operator's tool says it again: obeyed
    assert after.refusal(start) == "replayed"


def test_the_file_keeps_the_newest_ids_and_stays_bounded(tmp_path: Path) -> None:
    path, c = tmp_path / OBEYED, Clocks()
    gate = _daemon_gate(path, c, capacity=4)
    odd = ["x\ny", 'q"uo\\te', "é"]  # any id the bus accepts round-trips
    ids = [f"id{i}" for i in range(20)] + odd
    for cid in ids:
        assert gate.refusal(_cmd(cid, c.wall_s + 10.0)) in (None, "too_many")
        c.wait(100.0)  # past LIFETIME: the gate frees its oldest
    assert len(path.read_bytes().splitlines()) <= 2 * 4 + 1
    assert ObeyedLog(path, 4).load() == ids[-4:]


def test_lines_that_are_not_ids_are_skipped(tmp_path: Path) -> None:
    path = tmp_path / OBEYED
    path.write_bytes(b'"good"\nnot json\n42\n""\n"' + b"x" * 500 + b'"\n\xff\xfe\n"also"\n')
    assert ObeyedLog(path, 10).load() == ["good", "also"]


def test_a_file_that_cannot_be_written_is_logged_once_and_the_gate_goes_on(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    c = Clocks()
    log = ObeyedLog(tmp_path / "gone" / OBEYED, CAPACITY)
    gate = CommandGate(c.wall, clock=c.mono, known=log.load(), remember=log.add)
    with caplog.at_level(logging.ERROR):
        for cid in ("a", "b", "c"):
            assert gate.refusal(_cmd(cid, c.wall_s + 10.0)) is None
    assert gate.refusal(_cmd("a", c.wall_s + 10.0)) == "replayed"
    assert caplog.text.count("cannot be kept") == 1


def test_the_state_folder_is_ours_alone_or_not_used(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = CompanionConfig(state_dir=str(tmp_path / "s" / "vehicle{id}"))
    folder = state_dir(cfg, 3)
    assert folder == tmp_path / "s" / "vehicle3"
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    folder.chmod(0o777)
    with caplog.at_level(logging.WARNING):
        assert state_dir(cfg, 3) is None
    assert "lets others write there" in caplog.text
    folder.rmdir()
    os.symlink(tmp_path, folder)
    assert state_dir(cfg, 3) is None


def test_the_default_folder_is_per_swarm_and_vehicle(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    folder = state_dir(CompanionConfig(swarm="beta"), 7)
    assert folder == tmp_path / "swarm-companion" / "beta" / "vehicle7" and folder.is_dir()
