"""The compiled law's cache in a shared temporary directory is ours alone (companion.law.jit):
numba loads a cache with pickle, so a folder another user can write runs their code."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from companion.law import jit
from companion.law.jit import private_tmp_dir


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.lstat().st_mode)


def test_our_folder_is_made_private_and_used_again(tmp_path: Path) -> None:
    first = private_tmp_dir(tmp_path)
    assert first == tmp_path / f"swarm-companion-{os.getuid()}"
    assert _mode(first) == 0o700 and private_tmp_dir(tmp_path) == first


def test_a_planted_folder_a_link_or_a_loose_mode_is_not_used(tmp_path: Path) -> None:
    name = f"swarm-companion-{os.getuid()}"
    planted = tmp_path / "a"
    planted.mkdir()
    (planted / name).mkdir(mode=0o777)
    (planted / name).chmod(0o777)  # writable by anyone (another user's, or left loose)
    got = private_tmp_dir(planted)
    assert got != planted / name and got.parent == planted and _mode(got) == 0o700
    linked = tmp_path / "b"
    linked.mkdir()
    (linked / name).symlink_to(planted / name)
    got = private_tmp_dir(linked)
    assert got.parent == linked and not got.is_symlink() and _mode(got) == 0o700
    if os.getuid() == 0:  # as root a folder can be given to another user
        other = tmp_path / "c"
        other.mkdir()
        (other / name).mkdir(mode=0o700)
        os.chown(other / name, 54321, -1)
        assert private_tmp_dir(other) != other / name


def test_a_cache_home_under_a_folder_others_may_write_is_not_used(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """HOME=/tmp, or an XDG_CACHE_HOME anyone may write: the cache goes to our private
    folder in the temporary directory instead."""
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    mine = tmp_path / "mine"
    monkeypatch.setenv("XDG_CACHE_HOME", str(mine))
    assert jit._cache_dir().parent == mine / "swarm-companion"
    assert _mode(mine / "swarm-companion") == 0o700
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)  # anyone may rename our folder out of it and plant theirs
    monkeypatch.setenv("XDG_CACHE_HOME", str(shared))
    monkeypatch.setattr(jit.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    got = jit._cache_dir().parent
    assert got == tmp_path / "tmp" / f"swarm-companion-{os.getuid()}"
    (mine / "swarm-companion").chmod(0o777)  # our own folder left loose
    monkeypatch.setenv("XDG_CACHE_HOME", str(mine))
    assert jit._cache_dir().parent == got


def test_a_planted_folder_costs_one_private_folder_not_one_a_start(tmp_path: Path) -> None:
    """Another user's ``swarm-companion-<uid>``: every start uses the same private folder of
    ours instead of leaving a fresh one behind; a loose or linked look-alike is not it."""
    name = f"swarm-companion-{os.getuid()}"
    (tmp_path / name).mkdir(mode=0o777)
    (tmp_path / name).chmod(0o777)
    (tmp_path / f"{name}-0loose").mkdir(mode=0o777)
    (tmp_path / f"{name}-0loose").chmod(0o777)
    (tmp_path / f"{name}-0link").symlink_to(tmp_path / name)
    first = private_tmp_dir(tmp_path)
    assert first.name.startswith(f"{name}-") and _mode(first) == 0o700
    assert not first.is_symlink() and first.name not in (f"{name}-0loose", f"{name}-0link")
    assert all(private_tmp_dir(tmp_path) == first for _ in range(5))
    assert len(list(tmp_path.iterdir())) == 4
