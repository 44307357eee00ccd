"""Zenoh-like traffic across relays, from one process: every client sends a fixed-size
record at a fixed rate, every server echoes it, every client times the round trips.

:class:`Traffic` owns its sockets on every host (:func:`swarm_tools.netbed.netns.entered`)
and serves them from one ``selectors`` loop. Used by :mod:`swarm_tools.bench.relay_cpu` to
give the old relays (one process per host) and the hub (one process) the same load.
"""

from __future__ import annotations

import random
import selectors
import socket
import struct
import time
from dataclasses import dataclass, field

from swarm_tools.netbed.netns import entered

_FMT = "!Id"  # sequence, send time (monotonic s)


@dataclass(eq=False)
class _Conn:
    sock: socket.socket
    group: str | None  # a client's group (its RTTs are kept); None: an echoing server
    buf: bytearray = field(default_factory=bytearray)
    out: bytearray = field(default_factory=bytearray)


class Traffic:
    """Servers and clients of named groups; :meth:`run` sends and echoes for a while."""

    def __init__(self, size: int = 200, rate: float = 20.0, seed: int = 0) -> None:
        self.size, self.period = max(struct.calcsize(_FMT), size), 1.0 / rate
        self.sel = selectors.DefaultSelector()
        self.clients: list[_Conn] = []
        self.rtts: dict[str, list[float]] = {}
        self.rng = random.Random(seed)
        self.seq = 0

    def serve(self, netns: str | None, addr: tuple[str, int]) -> None:
        """An echoing server on ``addr`` in ``netns``."""
        with entered(netns):
            srv = socket.create_server(addr, reuse_port=False)
        srv.setblocking(False)
        self.sel.register(srv, selectors.EVENT_READ, None)

    def connect(self, group: str, netns: str | None, addr: tuple[str, int]) -> None:
        """A client in ``netns`` of ``group`` to ``addr`` (connected before this returns,
        its far end accepted by :meth:`run`)."""
        with entered(netns):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.settimeout(10.0)
        s.connect(addr)
        s.setblocking(False)
        conn = _Conn(s, group)
        self.clients.append(conn)
        self.rtts.setdefault(group, [])
        self.sel.register(s, selectors.EVENT_READ, conn)

    def _send(self, conn: _Conn, data: bytes) -> None:
        if conn.out:
            conn.out += data
            return
        try:
            sent = conn.sock.send(data)
        except BlockingIOError:
            sent = 0
        conn.out += data[sent:]
        if conn.out:
            self.sel.modify(conn.sock, selectors.EVENT_READ | selectors.EVENT_WRITE, conn)

    def _event(self, key: selectors.SelectorKey, mask: int, now: float, keep: bool) -> None:
        conn: _Conn | None = key.data
        if conn is None:  # a listener
            s, _ = key.fileobj.accept()  # type: ignore[union-attr]
            s.setblocking(False)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.sel.register(s, selectors.EVENT_READ, _Conn(s, None))
            return
        if mask & selectors.EVENT_WRITE:
            sent = conn.sock.send(conn.out)
            del conn.out[:sent]
            if not conn.out:
                self.sel.modify(conn.sock, selectors.EVENT_READ, conn)
        if mask & selectors.EVENT_READ:
            data = conn.sock.recv(65536)
            if not data:
                raise ConnectionResetError("closed")
            if conn.group is None:
                self._send(conn, data)
                return
            conn.buf += data
            while len(conn.buf) >= self.size:
                _, at = struct.unpack_from(_FMT, conn.buf)
                del conn.buf[: self.size]
                if keep:
                    self.rtts[conn.group].append(now - at)

    def run(self, seconds: float, keep: bool = True) -> None:
        """Send and echo for ``seconds``; round trips kept if ``keep``. Every client sends
        once per period, in a new random order each time."""
        end = time.monotonic() + seconds
        due = time.monotonic()
        while (now := time.monotonic()) < end:
            if now >= due:
                self.rng.shuffle(self.clients)
                for conn in self.clients:
                    self.seq += 1
                    self._send(conn, struct.pack(_FMT, self.seq, now).ljust(self.size, b"\0"))
                due += self.period
            for key, mask in self.sel.select(max(0.0, min(due, end) - time.monotonic())):
                try:
                    self._event(key, mask, time.monotonic(), keep)
                except OSError:
                    self._drop(key)

    def _drop(self, key: selectors.SelectorKey) -> None:
        self.sel.unregister(key.fileobj)
        key.fileobj.close()  # type: ignore[union-attr]
        self.clients = [c for c in self.clients if c.sock is not key.fileobj]

    def close(self) -> None:
        for key in list(self.sel.get_map().values()):
            key.fileobj.close()  # type: ignore[union-attr]
        self.sel.close()
