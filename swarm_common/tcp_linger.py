"""Closing a Zenoh link must not block: turn SO_LINGER off on the process's TCP sockets.

Zenoh 1.10 sets ``SO_LINGER`` to 10 s on every TCP and TLS link (``TCP_LINGER_TIMEOUT``,
no config key). On Linux ``close()`` of such a socket with unsent data waits until that
data is acknowledged or the 10 s pass, even on a non-blocking socket. When a peer's host
is lost its link's send buffer never drains, so the Zenoh thread that drops the link
(one of its RX workers) sleeps 10 s in the kernel, and every task queued on it waits too.
With linger off ``close()`` returns at once and the kernel still delivers what is left in
the background (a graceful close stays graceful). A daemon thread clears the option on
every TCP socket of the process a few times a second; a socket closed before the guard
saw it keeps Zenoh's linger. Linux only (``/proc/self/fd``); elsewhere the guard finds nothing.
"""

from __future__ import annotations

import os
import socket
import stat
import struct
import threading

_LINGER_OFF = struct.pack("ii", 0, 0)
_FD_DIR = "/proc/self/fd"


def unlinger(fd: int) -> bool:
    """Turn ``SO_LINGER`` off on ``fd`` if it is a TCP socket with linger on; True if it
    was. Works on a duplicate (the socket is shared); any error leaves ``fd`` as it was."""
    try:
        dup = os.dup(fd)
    except OSError:
        return False
    try:
        s = socket.socket(fileno=dup)
    except OSError:
        os.close(dup)
        return False
    with s:  # closes the duplicate only: the owner's descriptor keeps the socket open
        try:
            if s.type != socket.SOCK_STREAM or s.family not in (socket.AF_INET, socket.AF_INET6):
                return False
            on, _ = struct.unpack("ii", s.getsockopt(socket.SOL_SOCKET, socket.SO_LINGER, 8))
            if not on:
                return False
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, _LINGER_OFF)
            return True
        except OSError:
            return False


def socket_fds(fd_dir: str = _FD_DIR) -> dict[int, int]:
    """The process's socket descriptors: fd -> socket inode."""
    out: dict[int, int] = {}
    try:
        names = os.listdir(fd_dir)
    except OSError:
        return out
    for name in names:
        try:
            st = os.stat(f"{fd_dir}/{name}")
        except (OSError, ValueError):
            continue
        if stat.S_ISSOCK(st.st_mode) and name.isdigit():
            out[int(name)] = st.st_ino
    return out


class LingerGuard:
    """Clears ``SO_LINGER`` on new TCP sockets of this process every ``period_s``."""

    def __init__(self, period_s: float = 0.2) -> None:
        self.period_s = period_s
        self.cleared = 0  # sockets whose linger this guard turned off
        self._done: set[int] = set()  # inodes cleared (Zenoh sets linger once, after connect)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="linger-guard", daemon=True)

    def scan(self) -> int:
        """One pass over the sockets not cleared before (a dialling socket gets its linger
        only once connected, so one seen without it is looked at again); how many had it."""
        fds = socket_fds()
        new = 0
        for fd, inode in fds.items():
            if inode not in self._done and unlinger(fd):
                self._done.add(inode)
                new += 1
        self._done &= set(fds.values())  # forget closed sockets (inodes are reused)
        self.cleared += new
        return new

    def start(self) -> LingerGuard:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.scan()
