"""One delaying TCP relay process for every link of the bed (the cheap form of ``relay.py``).

``python -m swarm_tools.netbed.hub --delay S [--tick S] --link NETNS LISTEN TO ...`` listens
on ``LISTEN`` (HOST:PORT) inside namespace ``NETNS`` for each ``--link`` (``-`` for NETNS:
where the hub runs), opens a connection to ``TO`` in that same namespace for each one it
accepts, and forwards each direction's bytes ``--delay`` s after they arrived, in order. A
connection that fails or ends closes its partner (its end is delivered after the bytes
before it); the hub itself goes on.

Its sockets are made with :func:`swarm_tools.netbed.netns.entered` (a socket stays in the
namespace it was made in), so one single-threaded ``selectors`` loop serves every host, and
one :class:`~swarm_tools.netbed.delayline.DelayLine` heap times every direction: a wake-up
per ``--tick`` at most, not one task and one timer per direction and process as the old
relay had. ``--tick`` lengthens the delay by up to that much (never shortens it).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import selectors
import signal
import socket
import sys
import time
from dataclasses import dataclass, field
from types import FrameType

from swarm_tools.netbed.delayline import DelayLine, wake_at
from swarm_tools.netbed.netns import entered

HIGH_WATER = 4 << 20  # bytes held for one direction: its source is not read beyond this


def _endpoint(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


@dataclass(frozen=True)
class Link:
    netns: str | None
    listen: tuple[str, int]
    to: tuple[str, int]


@dataclass(eq=False)
class Side:
    """One socket of a relayed connection, with what is due to be written to it."""

    sock: socket.socket
    connected: bool
    out: bytearray = field(default_factory=bytearray)
    ending: bool = False  # its end is due: close once ``out`` is written
    reading: bool = True
    eof: bool = False  # its end was read
    held: int = 0  # bytes on their way to this side (in the delay line or ``out``)
    peer: Side | None = None
    registered: int = 0


class _StopError(Exception):
    pass


def _socket(netns: str | None) -> socket.socket:
    with entered(netns):
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setblocking(False)
    return s


class Hub:
    """The relay's state: listeners, connections, the delay line; :meth:`run` serves."""

    def __init__(self, links: list[Link], delay: float, tick: float = 0.005) -> None:
        self.sel = selectors.DefaultSelector()
        self.line: DelayLine[Side] = DelayLine(delay)
        self.tick = tick
        self.wakeups = 0
        self.relayed = 0  # bytes written
        self.addresses: list[tuple[str, int]] = []  # each link's listening address
        for link in links:
            srv = _socket(link.netns)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind(link.listen)
            srv.listen(64)
            self.addresses.append(srv.getsockname())
            self.sel.register(srv, selectors.EVENT_READ, link)

    def _watch(self, side: Side) -> None:
        want = selectors.EVENT_READ if side.reading and side.connected else 0
        if side.out or not side.connected:
            want |= selectors.EVENT_WRITE
        if want == side.registered:
            return
        if side.registered == 0:
            self.sel.register(side.sock, want, side)
        elif want == 0:
            self.sel.unregister(side.sock)
        else:
            self.sel.modify(side.sock, want, side)
        side.registered = want

    def _accept(self, srv: socket.socket, link: Link) -> None:
        try:
            conn, _ = srv.accept()
        except OSError:
            return
        conn.setblocking(False)
        try:
            out = _socket(link.netns)
        except OSError:
            conn.close()
            return
        for s in (conn, out):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        a, b = Side(conn, True), Side(out, False)
        a.peer, b.peer = b, a
        if out.connect_ex(link.to) not in (0, errno.EINPROGRESS):
            self._close(a)
            return
        self._watch(a)
        self._watch(b)

    def _close(self, side: Side) -> None:
        for s in (side, side.peer):
            if s is None or s.sock.fileno() < 0:
                continue
            if s.registered:
                self.sel.unregister(s.sock)
                s.registered = 0
            self.line.drop(s)
            s.sock.close()

    def _readable(self, side: Side, now: float) -> None:
        assert side.peer is not None
        try:
            data = side.sock.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            self._close(side)
            return
        self.line.push(side.peer, now, data)
        side.peer.held += len(data)
        side.eof = not data
        if side.eof or side.peer.held > HIGH_WATER:
            side.reading = False  # its end is on the way, or its partner is far behind
            self._watch(side)

    def _writable(self, side: Side) -> None:
        if not side.connected:
            if side.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR) != 0:
                self._close(side)  # the connection failed: its partner goes too
                return
            side.connected = True
        self._flush(side)

    def _flush(self, side: Side) -> None:
        if side.sock.fileno() < 0:
            return
        if side.connected and side.out:
            try:
                sent = side.sock.send(side.out)
            except BlockingIOError:
                sent = 0
            except OSError:
                self._close(side)
                return
            del side.out[:sent]
            side.held -= sent
            self.relayed += sent
        if side.ending and not side.out:
            self._close(side)
            return
        peer = side.peer
        if peer is not None and not peer.reading and not peer.eof and side.held < HIGH_WATER:
            peer.reading = True
            self._watch(peer)
        self._watch(side)

    def _due(self, now: float) -> None:
        for side, chunks in self.line.pop_due(now).items():
            for data in chunks:
                if data:
                    side.out += data
                else:
                    side.ending = True
            self._flush(side)

    def step(self, now: float | None = None) -> None:
        """Wait for the next event or due wake-up (at most 0.5 s) and handle what came."""
        now = time.monotonic() if now is None else now
        wake = wake_at(self.line.next_due(), self.tick)
        events = self.sel.select(min(0.5, max(0.0, wake - now)))
        now = time.monotonic()
        for key, mask in events:
            if isinstance(key.data, Link):
                self._accept(key.fileobj, key.data)  # type: ignore[arg-type]
                continue
            side: Side = key.data
            if side.sock.fileno() < 0:
                continue  # closed with its partner earlier in this batch
            if mask & selectors.EVENT_WRITE:
                self._writable(side)
            if mask & selectors.EVENT_READ and side.sock.fileno() >= 0:
                self._readable(side, now)
        if now >= wake:
            self.wakeups += 1
            self._due(now)

    def run(self) -> None:
        """Serve until SIGTERM or SIGINT; then close every socket."""

        def stop(signum: int, frame: FrameType | None) -> None:
            raise _StopError

        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, stop)
        with contextlib.suppress(_StopError):
            while True:
                self.step()
        self.close()

    def close(self) -> None:
        for key in list(self.sel.get_map().values()):
            key.fileobj.close()  # type: ignore[union-attr]
        self.sel.close()


def _link(values: list[str]) -> Link:
    netns, listen, to = values
    return Link(None if netns == "-" else netns, _endpoint(listen), _endpoint(to))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_tools.netbed.hub")
    p.add_argument("--link", nargs=3, action="append", required=True,
                   metavar=("NETNS", "LISTEN", "TO"), help="- for this namespace")  # fmt: skip
    p.add_argument("--delay", type=float, default=0.2, help="s, each direction")
    p.add_argument("--tick", type=float, default=0.005, help="s: wake-up granularity")
    a = p.parse_args(argv)
    links = [_link(v) for v in a.link]
    hub = Hub(links, max(0.0, a.delay), max(0.0, a.tick))
    print(f"relay hub: {len(links)} links, {a.delay * 1000:g} ms, tick {a.tick * 1000:g} ms",
          flush=True)  # fmt: skip
    started = time.monotonic()
    hub.run()
    took = max(1e-9, time.monotonic() - started)
    print(f"relay hub: {hub.relayed} bytes relayed, {hub.wakeups / took:.1f} wake-ups/s",
          flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
