"""pymavlink's UDP link, made to keep to one peer: the autopilot.

pymavlink's ``udpin`` remembers every source address it ever heard and sends each frame to
all of them (20,000 spoofed source ports meant 20,000 ``sendto`` per setpoint, for good),
and ``udpout`` answers whoever sends. :class:`PinnedUdp` instead

* once :meth:`pin`-ned, drops every datagram from another source address unparsed, counted
  as ``foreign_datagrams``, so a stranger costs one ``recvfrom`` and leaves nothing behind;
* sends only to an address it chose: ``udpout``'s configured destination, or for ``udpin``
  the pinned peer (nothing at all before one is pinned: ``unsent_no_peer``);
* parses each datagram alone, as a fresh parser that shares the link's signing state would
  (:func:`~swarm_common.mavlink_signing.parse_datagram`: a datagram is a unit, a truncated
  frame cannot swallow the next datagram's), and tags each message with the address it
  came from (:attr:`last_address`), unless a shortcut took it in whole (the driver's
  :meth:`~companion.autopilot.mavlink_driver.MavlinkDriver._shortcut`);
* reads at most :attr:`budget` datagrams between two :meth:`refill` calls, so a flood
  cannot hold one poll for long.

mavfile's own bookkeeping (message cache, per-system and per-parameter state) is not kept:
the driver keeps what it needs, and strangers must leave no state.
"""

from __future__ import annotations

import errno
import os
import select
import socket
from collections import Counter, deque
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from swarm_common.mavlink_signing import datagram_parser, parse_datagram

Address = tuple[str, int]
DATAGRAMS_PER_POLL = 2000


class PinnedUdp(mavutil.mavudp):
    """A ``udpin:`` or ``udpout:`` link that hears and answers one peer."""

    def __init__(
        self, device: str, listen: bool, source_system: int, source_component: int,
        counters: Counter[str],
    ) -> None:  # fmt: skip
        host, sep, port = device.rpartition(":")
        if not sep or not host:
            raise ValueError("UDP ports must be specified as host:port")
        # mavudp's own __init__ binds with SO_REUSEADDR, which on Linux lets another process
        # bind the same UDP port and take the autopilot's datagrams: bound here without it.
        self.port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp_server = listen
        self.broadcast = False
        self.timeout = 0
        self.clients: set[Address] = set()  # pymavlink's; never filled here
        self.clients_last_alive: dict[Address, float] = {}
        self.resolved_destination_addr = None
        try:
            if listen:
                self.port.bind((host, int(port)))
            else:
                self.destination_addr = (socket.gethostbyname(host), int(port))
        except (OSError, ValueError):
            self.port.close()
            raise
        mavutil.set_close_on_exec(self.port.fileno())
        self.port.setblocking(False)
        self.last_address: Address | None = None  # where the last returned message came from
        mavutil.mavfile.__init__(
            self, self.port.fileno(), device, source_system=source_system,
            source_component=source_component, input=listen,
        )  # fmt: skip
        self.counters = counters
        self.peer: Address | None = None  # pinned: the only source heard
        self.budget = DATAGRAMS_PER_POLL
        self._queue: deque[tuple[Any, Address]] = deque()
        self._parser: Any = None  # made again if the link's signing state is replaced
        self._readable = select.poll()  # after a datagram, whether another waits: see recv
        self._readable.register(self.port.fileno(), select.POLLIN)
        self._unasked = False  # the next read goes ahead without asking (see refill)

    # ------------------------------------------------------------------------- peer
    def pin(self, address: Address) -> None:
        """Hear only ``address`` from now on (and, for udpin, answer only it)."""
        self.peer = address
        self._queue = deque(item for item in self._queue if item[1] == address)

    def unpin(self) -> None:
        self.peer = None

    def refill(self, readable: bool = False) -> None:
        """A new poll: the datagram budget starts again. ``readable``: the caller knows a
        datagram waits (the first read need not ask)."""
        self.budget = DATAGRAMS_PER_POLL
        self._unasked = readable

    # ---------------------------------------------------------------------- receive
    def recv(self, n: int | None = None) -> bytes:
        """The next datagram from an acceptable source (b"" when none is waiting). The first
        read after :meth:`refill` ``(readable=True)`` just tries; every other one asks
        ``poll`` first, which costs less than the EAGAIN of a read that
        finds nothing (a Python exception)."""
        while self.budget > 0:
            if not self._unasked and not self._readable.poll(0):
                return b""
            self._unasked = False
            try:
                data, addr = self.port.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
            except BlockingIOError:  # EAGAIN, EWOULDBLOCK: nothing waiting
                return b""
            except OSError as err:
                if err.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    return b""
                raise
            self.budget -= 1
            if self.peer is not None and addr != self.peer:
                self.counters["foreign_datagrams"] += 1
                continue
            self.last_address = addr
            return bytes(data)
        return b""

    def parser(self) -> Any:
        """The link's datagram parser (made again when its signing state is replaced)."""
        parser = self._parser
        if parser is None or parser.signing is not self.mav.signing:
            parser = self._parser = datagram_parser(self.mav.signing)
        return parser

    def parse(self, data: bytes) -> list[Any]:
        """The messages of one datagram, parsed on its own; one pymavlink cannot even
        classify is counted (``bad_data``) and gives none."""
        try:
            return parse_datagram(self.parser(), data)
        except Exception:
            self.counters["bad_data"] += 1
            return []

    def recv_msg(self) -> Any:
        """The next message, each datagram parsed on its own (None when none is waiting)."""
        while not self._queue:
            data = self.recv()
            if not data:
                return None
            addr = self.last_address
            assert addr is not None
            self._queue.extend((m, addr) for m in self.parse(data))
        msg, self.last_address = self._queue.popleft()
        return msg

    # ------------------------------------------------------------------------- send
    def write(self, buf: bytes) -> None:
        dest = self.peer if self.udp_server else self.destination_addr
        if dest is None:
            self.counters["unsent_no_peer"] += 1
            return
        try:
            self.port.sendto(buf, dest)
        except OSError:
            self.counters["send_error"] += 1
