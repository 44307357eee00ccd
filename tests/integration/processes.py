"""Processes a test starts and what they leave: one place for the launch, the stop and the
check that nothing is left behind (no child process, no port held)."""

from __future__ import annotations

import io
import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, AnyStr


def swarm(*args: str) -> subprocess.Popen[bytes]:
    """``swarm ARGS…`` as a process of its own, stdout and stderr together on a pipe."""
    return subprocess.Popen(
        [sys.executable, "-m", "swarm_tools.cli", *args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip


def stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGKILL) -> None:
    """Send ``sig`` if it still runs, and reap it."""
    if proc.poll() is None:
        proc.send_signal(sig)
        proc.wait(15)


def ours(tmp_path: Path, needle: str = "") -> list[int]:
    """Live processes whose command line names this test's folder (and ``needle``)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            zombie = "Z (zombie)" in (entry / "status").read_text()
        except OSError:
            continue
        if str(tmp_path) in cmdline and needle in cmdline and not zombie:
            found.append(int(entry.name))
    return found


def kill_ours(tmp_path: Path) -> None:
    """SIGKILL whatever :func:`ours` finds (there should be nothing)."""
    for pid in ours(tmp_path):
        os.kill(pid, signal.SIGKILL)


def port_free(kind: int, port: int) -> bool:
    """Nobody holds the port (closed connections in TIME_WAIT do not count, as for a server
    restarting on it with SO_REUSEADDR)."""
    with socket.socket(socket.AF_INET, kind) as s:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def lines_until(stream: IO[AnyStr], done: Callable[[AnyStr], bool], timeout: float) -> list[AnyStr]:
    """Lines read from a child's pipe until ``done(line)``, the pipe's end, or ``timeout``
    s: a child that prints nothing cannot hang the test (``readline`` alone would block).
    Reads the descriptor itself, so no line waits unseen in the file object's buffer (where
    ``select`` cannot see it); what follows the line that was ``done`` in the same read is
    not kept."""
    text = isinstance(stream, io.TextIOBase)
    fd, pending, lines = stream.fileno(), b"", []
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        ready, _, _ = select.select([fd], [], [], left)
        chunk = os.read(fd, 65536) if ready else b""
        if not chunk:
            break
        pending += chunk
        while b"\n" in pending:
            raw, pending = pending.split(b"\n", 1)
            line = (raw + b"\n").decode(errors="replace") if text else raw + b"\n"
            lines.append(line)
            if done(line):  # type: ignore[arg-type]
                return lines  # type: ignore[return-value]
    return lines  # type: ignore[return-value]
