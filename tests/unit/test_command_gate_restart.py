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
from companion.obeyed_log import ObeyedLog, tail_bytes
from companion.observe import CAPACITY, CommandGate
from companion.state_dir import OBEYED, state_dir
from tests.unit.test_command_gate_clocks import Clocks, _cmd


class _Process:
    """What ``companion.runtime.build_companion`` makes for one process: its log and gate."""

    def __init__(self, path: Path | None, c: Clocks, capacity: int = CAPACITY) -> None:
        self.log = ObeyedLog(path, capacity)
        self.gate = CommandGate(
            c.wall, capacity, clock=c.mono, known=self.log.load(), remember=self.log.add
        )

    def killed(self) -> None:
        self.log.close()  # the kernel closes a killed process's file (and its lock)


@pytest.mark.parametrize("kept", [True, False], ids=["on-disk", "in-memory"])
def test_a_command_obeyed_before_a_restart_is_not_obeyed_again_after_it(
    tmp_path: Path, kept: bool
) -> None:
    path = tmp_path / OBEYED if kept else None
    c = Clocks()
    before = _Process(path, c)
    land = _cmd("18c2a0f1e2d3c4b5", c.wall_s + 10.0)
    assert before.gate.refusal(land) is None
    before.killed()
    c.wait(3.0)  # restarted by its supervisor; the recording replayed at once
    after = _Process(path, c)
    assert after.gate.refusal(land) == ("replayed" if kept else None)


def test_a_command_the_former_process_never_obeyed_is_obeyed_when_repeated(
    tmp_path: Path,
) -> None:
    c = Clocks()
    before = _Process(tmp_path / OBEYED, c)
    assert before.gate.refusal(_cmd("a1", c.wall_s + 10.0)) is None
    start = _cmd("a2", c.wall_s + 10.0)  # sent while the daemon restarted
    before.killed()
    c.wait(2.0)
    after = _Process(tmp_path / OBEYED, c).gate
    assert after.refusal(start) is None  # the operator's tool says it again: obeyed
    assert after.refusal(start) == "replayed"


def test_a_full_file_never_makes_a_new_command_wait(tmp_path: Path) -> None:
    """4096 ids of a former process are refused as replays, not counted as ``too_many``."""
    path, c = tmp_path / OBEYED, Clocks()
    path.write_bytes(b"".join(f'"old{i}"\n'.encode() for i in range(CAPACITY)))
    after = _Process(path, c).gate
    assert after.refusal(_cmd("land-now", c.wall_s + 10.0)) is None
    assert after.refusal(_cmd("old7", c.wall_s + 10.0)) == "replayed"


def test_the_file_keeps_the_newest_ids_and_stays_bounded(tmp_path: Path) -> None:
    path, c = tmp_path / OBEYED, Clocks()
    p = _Process(path, c, capacity=4)
    odd = ["x\ny", 'q"uo\\te', "é", "\U0001f600" * 64]  # any id the bus accepts round-trips
    ids = [f"id{i}" for i in range(20)] + odd
    for cid in ids:
        assert p.gate.refusal(_cmd(cid, c.wall_s + 10.0)) in (None, "too_many")
        c.wait(100.0)  # past LIFETIME: the gate frees its oldest
    p.killed()
    assert len(path.read_bytes().splitlines()) <= 2 * 4 + 1
    assert ObeyedLog(path, 4).load() == ids[-4:]


def test_a_torn_last_line_is_ended_before_the_next_id(tmp_path: Path) -> None:
    path = tmp_path / OBEYED
    path.write_bytes(b'"good"\n"ab')  # a power cut mid-write
    log = ObeyedLog(path, 10)
    assert log.load() == ["good"]
    log.add("next", list)
    log.close()
    assert ObeyedLog(path, 10).load() == ["good", "next"]


def test_a_second_process_for_the_same_file_keeps_its_ids_in_memory(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path, c = tmp_path / OBEYED, Clocks()
    first = _Process(path, c)
    with caplog.at_level(logging.ERROR):
        second = _Process(path, c)
    assert "another process" in caplog.text and second.log.failed
    assert second.gate.refusal(_cmd("b1", c.wall_s + 10.0)) is None  # obeys, in memory
    assert first.gate.refusal(_cmd("a1", c.wall_s + 10.0)) is None
    first.killed()
    assert ObeyedLog(path, 10).load() == ["a1"]  # the second never wrote over the first


def test_only_a_regular_file_is_read(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    fifo = tmp_path / OBEYED
    os.mkfifo(fifo)  # would block the start forever if opened to read
    with caplog.at_level(logging.ERROR):
        log = ObeyedLog(fifo, 10)
        assert log.load() == [] and log.failed
    assert "not a regular file" in caplog.text


def test_only_the_files_tail_is_read(tmp_path: Path) -> None:
    path = tmp_path / OBEYED
    junk = b"x" * (tail_bytes(4) * 3)  # a huge line of no id, then ids
    path.write_bytes(junk + b'\n"a"\n"b"\n')
    assert ObeyedLog(path, 4).load() == ["a", "b"]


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


def test_no_home_to_be_found_keeps_the_ids_in_memory(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.delenv("XDG_STATE_HOME", raising=False)

    def no_home() -> Path:
        raise RuntimeError("Could not determine home directory.")

    monkeypatch.setattr(Path, "home", staticmethod(no_home))
    with caplog.at_level(logging.WARNING):
        assert state_dir(CompanionConfig(), 1) is None
    assert "home directory" in caplog.text
