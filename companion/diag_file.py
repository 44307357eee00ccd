"""A diagnostic file (the tick log, a tlog) that can never fail the flight.

A full disk, a removed or read-only mount, or an I/O error turn a write or flush into an
exception. A diagnostic record is worth much less than the setpoint the same tick sends, so
the first failure is logged once, the file is closed, and nothing more is written to it;
:attr:`DiagnosticFile.failed` says why. Opening is not guarded: a path that cannot be
opened at start-up is a configuration error the caller reports.
"""

from __future__ import annotations

import contextlib
import logging
from typing import BinaryIO

log = logging.getLogger("companion")


class DiagnosticFile:
    """Appends bytes to ``path``; after the first OS error, drops them (see module doc)."""

    def __init__(self, path: str, what: str) -> None:
        self.path = path
        self.what = what  # what the file is, for the warning ("tick log", "tlog")
        self._file: BinaryIO | None = open(path, "ab")  # noqa: SIM115 (closed in close())
        self.failed: str | None = None  # why writing stopped (None: it did not)

    @property
    def open(self) -> bool:
        return self._file is not None

    def write(self, data: bytes) -> None:
        if self._file is not None:
            try:
                self._file.write(data)
            except (OSError, ValueError) as err:
                self._fail(err)

    def flush(self) -> None:
        if self._file is not None:
            try:
                self._file.flush()
            except (OSError, ValueError) as err:
                self._fail(err)

    def close(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            try:
                f.close()
            except (OSError, ValueError) as err:  # its last buffer could not be written
                self.failed = self.failed or str(err)

    def _fail(self, err: Exception) -> None:
        self.failed = str(err) or type(err).__name__
        log.warning(
            "%s %s: %s; no more is written to it (the flight goes on)",
            self.what, self.path, self.failed,
        )  # fmt: skip
        f, self._file = self._file, None
        if f is not None:
            with contextlib.suppress(OSError, ValueError):
                f.close()
