"""Accepting a vehicle's TCP clients, also when the process is out of file descriptors.

asyncio's own server, when ``accept`` fails with EMFILE, logs the error with a traceback
and retries a second later, once for each of up to 100 connections it tried in that
wake-up (Python 3.11): under ``ulimit -n`` just above the simulator's needs, 20 clients
wrote 3885 tracebacks (23 000 log lines) in 4 s, and the clients past the limit waited in
the backlog, never served and never told. Here a spare descriptor is held back: when
``accept`` fails for want of descriptors, the spare is let go, the waiting client is
accepted on it and closed at once (``refused``: counted), and the spare is taken back.
Only those clients pay: the vehicles' UDP links and the step loop need no new descriptor.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections.abc import Callable

from swarm_common.fd_limit import OUT_OF_DESCRIPTORS, Spare, shed

ACCEPTS_PER_WAKE = 100  # connections taken from the backlog in one wake-up, at most
RETRY = 1.0  # s without accepting when not even the spare could be had


class Listener:
    """A listening TCP socket whose clients each get ``factory()``'s protocol; a client
    that cannot be given a descriptor is closed at once and ``refused()`` is called.
    Implements the part of :class:`asyncio.Server` the fleet uses (``close``,
    ``wait_closed``)."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        local: tuple[str, int],
        factory: Callable[[], asyncio.Protocol],
        spare: Spare,
        refused: Callable[[], None],
    ) -> None:
        """Binds and listens at once (raises OSError as binding does)."""
        self.loop, self.factory, self.spare, self.refused = loop, factory, spare, refused
        family, _, _, _, addr = socket.getaddrinfo(*local, type=socket.SOCK_STREAM)[0]
        self.sock = socket.create_server(addr, family=family)
        self.sock.setblocking(False)
        self._tasks: set[asyncio.Task[None]] = set()
        self._paused = False
        loop.add_reader(self.sock.fileno(), self._ready)

    def _ready(self) -> None:
        for _ in range(ACCEPTS_PER_WAKE):
            try:
                conn, _ = self.sock.accept()
            except (BlockingIOError, InterruptedError, ConnectionAbortedError):
                return
            except OSError as err:
                if err.errno in OUT_OF_DESCRIPTORS and self.spare.fd is not None:
                    if self._shed():
                        continue
                    return
                self._pause()  # no spare either, or another failure: not a busy loop
                return
            conn.setblocking(False)
            task = self.loop.create_task(self._serve(conn))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)

    def _shed(self) -> bool:
        """Accept a waiting client on the spare's descriptor and close it (counted). False:
        none was waiting."""
        if not shed(self.sock, self.spare):
            return False
        self.refused()
        return True

    def _pause(self) -> None:
        """Stop accepting for :data:`RETRY` s (no descriptor, not even the spare)."""
        if self._paused or self.sock.fileno() < 0:
            return
        self._paused = True
        self.loop.remove_reader(self.sock.fileno())
        self.loop.call_later(RETRY, self._resume)

    def _resume(self) -> None:
        self._paused = False
        if self.sock.fileno() >= 0:
            self.spare.take()
            self.loop.add_reader(self.sock.fileno(), self._ready)

    async def _serve(self, conn: socket.socket) -> None:
        try:
            await self.loop.connect_accepted_socket(self.factory, sock=conn)
        except Exception:  # an OSError, or the protocol's own set-up failing: never a leak
            conn.close()
            self.refused()

    def close(self) -> None:
        """Stop listening (the clients served stay until the fleet closes their links)."""
        if self.sock.fileno() >= 0:
            if not self._paused:
                self.loop.remove_reader(self.sock.fileno())
            self.sock.close()

    async def wait_closed(self) -> None:
        """Let the clients being set up finish (none is accepted after :meth:`close`)."""
        for task in list(self._tasks):
            with contextlib.suppress(Exception):
                await task
