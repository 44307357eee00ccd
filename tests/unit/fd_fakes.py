"""An open-file limit played by a count of free descriptors, which a listening socket's
``accept`` and a :class:`~swarm_common.fd_limit.Spare` draw on as the kernel's do: accept
fails with EMFILE, before it looks for a waiting client, when none is free."""

from __future__ import annotations

import errno
import socket

from swarm_common import fd_limit


class Limit:
    free = 0  # descriptors to be had below the open-file limit


class Spare(fd_limit.Spare):
    def __init__(self, limit: Limit) -> None:
        self.limit = limit
        super().__init__()

    def take(self) -> bool:
        if self.fd is None:
            if self.limit.free <= 0:
                return False
            self.limit.free -= 1
            self.fd = -1  # a stand-in: no real descriptor is held
        return True

    def release(self) -> bool:
        if self.fd is None:
            return False
        self.fd = None
        self.limit.free += 1
        return True


class Conn:
    def __init__(self, conn: socket.socket, limit: Limit) -> None:
        self.conn, self.limit = conn, limit

    def close(self) -> None:
        self.conn.close()
        self.limit.free += 1


class Sock:
    """The listening socket: ``accept`` needs a free descriptor (EMFILE before anything)."""

    def __init__(self, sock: socket.socket, limit: Limit) -> None:
        self.sock, self.limit, self.accepts = sock, limit, 0

    def accept(self) -> tuple[Conn, object]:
        self.accepts += 1
        if self.limit.free <= 0:
            raise OSError(errno.EMFILE, "Too many open files")
        conn, addr = self.sock.accept()
        self.limit.free -= 1
        return Conn(conn, self.limit), addr

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()
