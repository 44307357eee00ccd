"""The one place that decides how the law's inner functions are compiled.

Compiled code is cached on disk so that each process does not compile again. Numba checks
only the timestamp of the file a function is defined in, not of the functions it calls, so
a change in one law module could leave a stale copy inlined in another. The cache folder is
therefore named after a digest of every law source file: any edit starts a fresh cache.

Numba loads a cache's index with pickle and its object code as is: whoever can write the
folder runs code in every companion that uses it. Without a writable cache home the folder
is in the shared temporary directory, so there it is our own (``swarm-companion-<uid>``,
0700, checked: ours, a real folder, nobody else may write it); one planted by another user
is not used (a fresh private folder instead, compiled afresh).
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
    base = Path(root) if root else Path.home() / ".cache"
    if not os.access(base if base.exists() else base.parent, os.W_OK):
        return private_tmp_dir(Path(tempfile.gettempdir())) / f"law-{digest.hexdigest()[:16]}"
    return base / "swarm-companion" / f"law-{digest.hexdigest()[:16]}"


def private_tmp_dir(tmp: Path) -> Path:
    """``tmp/swarm-companion-<uid>``, made 0700, if it is ours alone (a folder, not a link,
    owned by us, writable by nobody else); else a fresh private folder in ``tmp``."""
    folder = tmp / f"swarm-companion-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700)
    except FileExistsError:
        pass
    except OSError:
        return Path(tempfile.mkdtemp(prefix="swarm-companion-", dir=tmp))
    st = folder.lstat()
    ours = stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid()
    if not ours or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return Path(tempfile.mkdtemp(prefix="swarm-companion-", dir=tmp))
    return folder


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
