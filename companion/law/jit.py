"""The one place that decides how the law's inner functions are compiled.

Compiled code is cached on disk so that each process does not compile again. Numba checks
only the timestamp of the file a function is defined in, not of the functions it calls, so
a change in one law module could leave a stale copy inlined in another. The cache folder is
therefore named after a digest of every law source file: any edit starts a fresh cache.

Numba loads a cache's index with pickle and its object code as is: whoever can write the
folder runs code in every companion that uses it. So the cache home's ``swarm-companion``
folder is used only if it is ours (a real folder, owned by us, writable by nobody else) in a
folder nobody else may rename it out of (ours or root's, not writable by others unless
sticky); a home under a shared directory (``HOME=/tmp``, a loose ``XDG_CACHE_HOME``) planted
by another user fails that. Otherwise, or without a writable cache home, the folder is in the
shared temporary directory, our own there (``swarm-companion-<uid>``, 0700, checked the same
way); one planted by another user is not used (a private ``swarm-companion-<uid>-*`` folder
instead, made once and used again by later starts).
"""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def _cache_dir() -> Path:
    digest = hashlib.sha256()
    for source in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    root = os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME")
    home = (Path(root) if root else Path.home() / ".cache") / "swarm-companion"
    name = f"law-{digest.hexdigest()[:16]}"
    try:
        home.mkdir(mode=0o700, parents=True, exist_ok=True)
        if ours_alone(home) and _guarded(home.parent):
            return home / name
    except OSError:  # no writable cache home
        pass
    return private_tmp_dir(Path(tempfile.gettempdir())) / name


def ours_alone(folder: Path) -> bool:
    """A real folder (not a link), owned by us, writable by nobody else."""
    st = folder.lstat()
    loose = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    return stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not loose


def _guarded(parent: Path) -> bool:
    """Nobody else may rename or replace what ``parent`` holds: it is ours or root's, and
    not writable by others unless sticky (as /tmp is)."""
    st = parent.stat()
    loose = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not st.st_mode & stat.S_ISVTX
    return st.st_uid in (0, os.getuid()) and not loose


def private_tmp_dir(tmp: Path) -> Path:
    """``tmp/swarm-companion-<uid>``, made 0700, if it is ours alone (:func:`ours_alone`);
    else (planted by another user) a private ``swarm-companion-<uid>-*`` folder of ours
    made by an earlier start, or a fresh one: one such folder, not one a start."""
    folder = tmp / f"swarm-companion-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700)
    except FileExistsError:
        pass
    except OSError:
        return _fallback_dir(tmp, folder.name)
    if not ours_alone(folder):
        return _fallback_dir(tmp, folder.name)
    return folder


def _fallback_dir(tmp: Path, name: str) -> Path:
    """The first ``tmp/<name>-*`` folder that is ours alone (in a folder nobody else may
    rename it out of), else a fresh private one (``mkdtemp``, 0700)."""
    prefix = f"{name}-"
    if _guarded(tmp):
        for candidate in sorted(tmp.glob(prefix + "*")):
            try:
                if ours_alone(candidate):
                    return candidate
            except OSError:  # gone meanwhile
                continue
    return Path(tempfile.mkdtemp(prefix=prefix, dir=tmp))


numba.config.CACHE_DIR = str(_cache_dir())  # type: ignore[attr-defined]


def cache_dir() -> str:
    """Where the compiled law is cached for this version of its sources."""
    return str(numba.config.CACHE_DIR)  # type: ignore[attr-defined]


def kernel(func: F) -> F:
    """Compile ``func`` to machine code (cached on disk; callable from Python too)."""
    compiled: Any = numba.njit(cache=True, fastmath=False, nogil=True)(func)
    return cast(F, compiled)


def inline_kernel(func: F) -> F:
    """:func:`kernel`, inlined into its compiled callers (no call boundary to cross)."""
    compiled: Any = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")(func)
    return cast(F, compiled)
