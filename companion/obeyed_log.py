"""The operator command ids a companion obeyed, kept on disk so a restart still refuses
their replay (:class:`~companion.observe.CommandGate` keeps them in memory for their
lifetime; a restarted daemon starts with the ones written here).

One JSON string a line, appended and handed to the kernel as each command is obeyed (so a
killed or crashed daemon loses none; a power cut may lose the last few). The newest
``capacity`` are read back; the file is rewritten with those once it holds twice as many.
Lines that are not an id are skipped. A file that cannot be opened or written is logged
once and the ids are then kept in memory only.
"""

from __future__ import annotations

import json
import logging
import os
from collections import deque
from collections.abc import Callable
from pathlib import Path

from companion.bus.vocabulary import MAX_COMMAND_ID

log = logging.getLogger("companion")

_MAX_LINE = 4 * MAX_COMMAND_ID + 8  # an id JSON-escaped, quotes and newline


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
        ids: deque[str] = deque(maxlen=self.capacity)
        try:
            with self.path.open("rb") as f:
                for line in f:
                    self._lines += 1
                    cmd_id = _id(line)
                    if cmd_id is not None:
                        ids.append(cmd_id)
        except FileNotFoundError:
            pass
        except OSError as err:
            self._fail(err)
            return list(ids)
        self._open()
        return list(ids)

    def add(self, cmd_id: str, recent: Callable[[], list[str]]) -> None:
        """Write ``cmd_id`` (``recent``: the ids the gate holds, oldest first, kept when the
        file is rewritten)."""
        if self._fd is None:
            return
        try:
            os.write(self._fd, _line(cmd_id))
        except OSError as err:
            self._fail(err)
            return
        self._lines += 1
        if self._lines > 2 * self.capacity:
            self._rewrite(recent()[-self.capacity :])

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def _open(self) -> None:
        assert self.path is not None
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
        except OSError as err:
            self._fail(err)

    def _rewrite(self, ids: list[str]) -> None:
        assert self.path is not None
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            tmp.write_bytes(b"".join(_line(i) for i in ids))
            os.replace(tmp, self.path)
        except OSError:
            return  # appended to as before; tried again at the next add
        self.close()
        self._lines = len(ids)
        self._open()

    def _fail(self, err: OSError) -> None:
        self.close()
        if not self.failed:
            log.error(
                "obeyed command ids cannot be kept in %s (%s): in memory only from now on (a "
                "restart would obey a replay of a command obeyed before it)",
                self.path, err.strerror,
            )  # fmt: skip
        self.failed = True
