"""The operator command ids a companion obeyed, kept on disk so a restart still refuses
their replay (:class:`~companion.observe.CommandGate` keeps them in memory for their
lifetime; a restarted daemon starts with the ones written here).

One JSON string a line, appended and handed to the kernel as each command is obeyed (so a
killed or crashed daemon loses none; a power cut may lose the last few, and a torn last
line is ended before the next is added). The newest ``capacity`` are read back, from at most
the file's last :func:`tail_bytes`; the file is rewritten with those once it holds twice as
many. Lines that are not an id are skipped. One process writes a file at a time (an
exclusive ``flock``): a second one for the same folder (a config's ``state_dir`` without
``{id}``, two daemons for one vehicle) is told so and keeps its ids in memory only, as it
does when the file is not a regular one or cannot be opened or written (logged once).
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import stat
from collections.abc import Callable
from pathlib import Path

from companion.bus.vocabulary import MAX_COMMAND_ID

log = logging.getLogger("companion")

# An id JSON-escaped: at most 12 bytes a character (a surrogate pair, ``\ud83d\ude00``),
# the quotes and the newline.
_MAX_LINE = 12 * MAX_COMMAND_ID + 3


def _line(cmd_id: str) -> bytes:
    return (json.dumps(cmd_id) + "\n").encode("ascii")


def _id(line: bytes) -> str | None:
    if len(line) > _MAX_LINE:
        return None
    try:
        value = json.loads(line)
    except ValueError:
        return None
    return value if isinstance(value, str) and 0 < len(value) <= MAX_COMMAND_ID else None


def tail_bytes(capacity: int) -> int:
    """The most of a file read at start: its last ``2 · capacity`` longest lines."""
    return 2 * capacity * _MAX_LINE


class ObeyedLog:
    """The obeyed ids of one vehicle, in ``path`` (None: nothing kept)."""

    def __init__(self, path: Path | None, capacity: int) -> None:
        self.path, self.capacity = path, capacity
        self._fd: int | None = None
        self._lines = 0
        self.failed = path is None

    def load(self) -> list[str]:
        """The newest ``capacity`` ids written (oldest first); opens the file to add to."""
        if self.path is None:
            return []
        try:
            self._open()
            if self._fd is None:
                return []
            data = self._tail(self._fd)
        except OSError as err:
            self._fail(err)
            return []
        lines = data.split(b"\n")
        torn = lines.pop()  # b"" when the file ends a line (or is empty)
        self._lines = len(lines)
        if torn:  # a power cut mid-write: end it, so the next id is a line of its own
            self._write(b"\n")
        ids = [i for line in lines if (i := _id(line)) is not None]
        return ids[-self.capacity :]

    def add(self, cmd_id: str, recent: Callable[[], list[str]]) -> None:
        """Write ``cmd_id`` (``recent``: the ids the gate holds, oldest first, kept when the
        file is rewritten)."""
        if self._fd is None or not self._write(_line(cmd_id)):
            return
        self._lines += 1
        if self._lines > 2 * self.capacity:
            self._rewrite(recent()[-self.capacity :])

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # and its lock
            self._fd = None

    def _tail(self, fd: int) -> bytes:
        """The file's last :func:`tail_bytes` (a first partial line dropped)."""
        size = os.fstat(fd).st_size
        start = max(size - tail_bytes(self.capacity), 0)
        data = os.pread(fd, size - start, start)
        if start > 0:
            data = data[data.find(b"\n") + 1 :] if b"\n" in data else b""
        return data

    def _open(self) -> None:
        """Open for reading and appending, a regular file only (a FIFO or device planted
        there would block or flood the start), and take its lock."""
        assert self.path is not None
        flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NONBLOCK | os.O_NOFOLLOW
        fd = os.open(self.path, flags, 0o600)
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise OSError(0, "not a regular file")
            os.set_blocking(fd, True)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise OSError(0, "another process keeps this vehicle's ids there") from None
        except OSError:
            os.close(fd)
            raise
        self._fd = fd

    def _write(self, data: bytes) -> bool:
        assert self._fd is not None
        try:
            os.write(self._fd, data)
        except OSError as err:
            self._fail(err)
            return False
        return True

    def _rewrite(self, ids: list[str]) -> None:
        assert self.path is not None
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            tmp.write_bytes(b"".join(_line(i) for i in ids))
            os.replace(tmp, self.path)  # our lock stays on the old file until reopened
        except OSError:
            return  # appended to as before; tried again at the next add
        self.close()
        self._lines = len(ids)
        try:
            self._open()
        except OSError as err:
            self._fail(err)

    def _fail(self, err: OSError) -> None:
        self.close()
        if not self.failed:
            log.error(
                "obeyed command ids cannot be kept in %s (%s): in memory only from now on (a "
                "restart would obey a replay of a command obeyed before it)",
                self.path, err.strerror or err,
            )  # fmt: skip
        self.failed = True
