"""UDP (and TCP) MAVLink endpoints of one vehicle, with link faults and the wire tap.

A link binds its local port and sends to its configured remote, like PX4 SITL's
``mavlink start -u 14580+i -o 14540+i``; it also answers every address it hears from
(dropped after 10 s of silence, and at most :data:`MAX_PEERS` of them: a flood from many
source ports would otherwise multiply every frame sent), so ``udpout:`` clients on
ephemeral ports work too.

Signing (:mod:`sim_bridge.signing`) is the link layer's: frames are verified as they are
parsed, refused ones never reach the autopilot (counted ``unsigned_refused`` or
``bad_signature``), SETUP_SIGNING is handled here, and frames out are signed when on.
"""

from __future__ import annotations

import asyncio
import random
import socket
from collections.abc import Callable
from typing import Any

from sim_bridge.autopilot import Autopilot
from sim_bridge.faults import LinkFaults
from sim_bridge.mavlink import Message, mav
from sim_bridge.signing import VehicleSigning
from sim_bridge.wiretap import WireTap

Address = tuple[str, int]
PEER_TIMEOUT = 10.0
MAX_PEERS = 16  # answered addresses besides the configured remote; the least recent goes
MAX_TCP_CLIENTS = 8  # per vehicle TCP port; more are closed at once (``tcp_refused``)
# Bytes a TCP client may leave unread: beyond, frames are dropped as a full serial port's
# are (``tcp_send_dropped``); a client that never reads once grew the simulator ~70 MB an hour.
MAX_TCP_BUFFERED = 64 * 1024


def dispatch(
    parser: Any, data: bytes, ap: Autopilot, tap: WireTap, vehicle: int, link: str, now: float,
    signing: VehicleSigning | None = None,
) -> None:  # fmt: skip
    """Parse ``data``, record each message in the tap, hand the good ones to the autopilot
    (with ``signing``: only those it does not refuse; SETUP_SIGNING goes to it)."""
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # a frame pymavlink cannot even classify
        ap.counters["bad_data"] += 1
        return
    for msg in msgs:
        if tap.enabled:
            tap.record(now, vehicle, "in", link, msg)
        if msg.get_type() == "BAD_DATA":
            ap.counters["bad_data"] += 1
            continue
        if signing is not None:
            refused = signing.refusal(msg, link)
            if refused is not None:
                ap.counters[refused] += 1
                continue
            if msg.get_type() == "SETUP_SIGNING":
                ap.counters[signing.setup(msg, ap.sysid, ap.armed)] += 1
                continue
        ap.handle(msg, link, now)


def outgoing(
    msg: Message, ap: Autopilot, tap: WireTap, vehicle: int, link: str, now: float, seq: int,
    signing: VehicleSigning | None = None,
) -> bytes:  # fmt: skip
    """Encode ``msg`` with the autopilot's ids and this link's sequence number ``seq``
    (each channel counts its own, as a real autopilot's), signed when ``signing`` is on for
    ``link``, and record it in the tap."""
    ap.encoder.seq = seq
    buf: bytes = msg.pack(ap.encoder) if signing is None else signing.pack(msg, ap.encoder, link)
    if tap.enabled:
        tap.record(now, vehicle, "out", link, msg)
    return buf


def bound_socket(local: Address) -> socket.socket:
    """A non-blocking UDP socket bound to ``local`` (for ``create_datagram_endpoint(sock=)``
    and :attr:`MavlinkLink.sock`); raises OSError as binding does."""
    family, kind, proto, _, addr = socket.getaddrinfo(*local, type=socket.SOCK_DGRAM)[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setblocking(False)
        sock.bind(addr)
    except OSError:
        sock.close()
        raise
    return sock


class Outbox:
    """The UDP frames of one physics step, sent together at its end (:meth:`flush`), in
    the order they were made: the same datagrams, from the same sockets, in the same order
    as when each went out as it was made, but as one burst of ``sendto`` calls: the
    kernel's send path stays warm and a receiver woken by the first finds the rest
    (session 11: about a fifth less kernel time a frame). A frame made outside a step
    (an acknowledgement, a delayed frame) goes out at once."""

    def __init__(self) -> None:
        self.open = False
        self.frames: list[tuple[MavlinkLink, bytes, Address]] = []

    def flush(self) -> None:
        """Send every waiting frame (each link's :meth:`MavlinkLink.send_now`); close the
        outbox. A send that raises costs only its own frame (counted ``send_failed`` on its
        vehicle); the rest of the step's frames still go out."""
        self.open = False
        frames, self.frames = self.frames, []
        for link, buf, addr in frames:
            try:
                link.send_now(buf, addr)
            except Exception:  # a transport's own error (closed mid-way, a bad address)
                link.ap.counters["send_failed"] += 1


class MavlinkLink(asyncio.DatagramProtocol):
    """One of a vehicle's MAVLink channels over UDP."""

    def __init__(
        self,
        vehicle: int,
        name: str,
        autopilot: Autopilot,
        remote: Address | None,
        tap: WireTap,
        faults: LinkFaults,
        clock: Callable[[], float],
        rng: random.Random,
        signing: VehicleSigning | None = None,
        outbox: Outbox | None = None,
    ) -> None:
        """``outbox``: the fleet's, where the frames of a step wait until its end."""
        self.vehicle = vehicle
        self.name = name
        self.ap = autopilot
        self.remote = remote
        self.tap = tap
        self.faults = faults
        self.clock = clock
        self.rng = rng
        self.signing = signing or VehicleSigning(None)
        self.peers: dict[Address, float] = {}
        self.seq = 0  # this channel's MAVLink sequence number
        self.transport: asyncio.DatagramTransport | None = None
        # The transport's own socket when the caller made it (:func:`bound_socket`): sent on
        # directly while the transport has nothing queued. The transport closes it.
        self.sock: socket.socket | None = None
        self.loop = asyncio.get_event_loop()
        self._encoder = autopilot.encoder  # the autopilot's, for its lifetime
        self.outbox = outbox

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: Address) -> None:
        if addr not in self.peers and len(self.peers) >= MAX_PEERS:
            del self.peers[min(self.peers, key=self.peers.__getitem__)]
            self.ap.counters["peers_evicted"] += 1
        self.peers[addr] = self.clock()
        if self.faults.loss and self.rng.random() < self.faults.loss:
            self.ap.counters["link_in_dropped"] += 1
            return
        if self.faults.latency > 0:
            self.loop.call_later(self.faults.latency, self._deliver, data)
        else:
            self._deliver(data)

    def _deliver(self, data: bytes) -> None:
        # A datagram is a unit: parse it alone, so a garbage one cannot eat the next.
        parser = self.signing.parser(self.name)
        dispatch(
            parser, data, self.ap, self.tap, self.vehicle, self.name, self.clock(), self.signing
        )

    def error_received(self, exc: Exception) -> None:
        self.ap.counters["socket_error"] += 1

    def send(self, msg: Message) -> None:
        """Encode and send to the remote and every live peer (the autopilot's callback)."""
        if self.transport is None:
            return
        if (
            self.signing.key is None and not self.peers and not self.tap.enabled
            and not self.faults.loss and not self.faults.latency and self.remote is not None
        ):  # fmt: skip
            # The common case, the frame :func:`outgoing` packs (signing off: the encoder's
            # own) to the remote alone, without the look-ups the general path needs.
            encoder = self._encoder
            encoder.seq = self.seq
            self.seq = (self.seq + 1) % 256
            self._sendto(msg.pack(encoder), self.remote)
            return
        now = self.clock()
        buf = outgoing(msg, self.ap, self.tap, self.vehicle, self.name, now, self.seq, self.signing)
        self.seq = (self.seq + 1) % 256  # a message lost below still used its number
        if self.faults.loss and self.rng.random() < self.faults.loss:
            self.ap.counters["link_out_dropped"] += 1
            return
        for addr in self._destinations(now):
            if self.faults.latency > 0:
                self.loop.call_later(self.faults.latency, self._sendto, buf, addr)
            else:
                self._sendto(buf, addr)

    def _sendto(self, buf: bytes, addr: Address) -> None:
        """Send now, or at the end of the step while the fleet's :class:`Outbox` is open."""
        outbox = self.outbox
        if outbox is not None and outbox.open:
            outbox.frames.append((self, buf, addr))
        else:
            self.send_now(buf, addr)

    def send_now(self, buf: bytes, addr: Address) -> None:
        """As the transport's ``sendto``, without its overhead while nothing is queued: a
        send that would block is queued by the transport, an error goes to
        :meth:`error_received`."""
        transport, sock = self.transport, self.sock
        if transport is None or transport.is_closing():
            return
        if sock is not None and not transport.get_write_buffer_size():  # type: ignore[attr-defined]
            try:
                sock.sendto(buf, addr)
                return
            except (BlockingIOError, InterruptedError):
                pass
            except OSError as exc:
                self.error_received(exc)
                return
        transport.sendto(buf, addr)

    def _destinations(self, now: float) -> list[Address]:
        if not self.peers:
            return [] if self.remote is None else [self.remote]
        stale = [a for a, t in self.peers.items() if now - t > PEER_TIMEOUT]
        for a in stale:
            del self.peers[a]
        out = list(self.peers)
        if self.remote is not None and self.remote not in self.peers:
            out.append(self.remote)
        return out

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None


class TcpClientLink(asyncio.Protocol):
    """One TCP client of a vehicle (ArduPilot SITL style: SERIAL0 on 5760 + 10·i).

    TCP is a byte stream, so one parser persists across reads. Each client is its own
    link with its own stream schedule, registered with the autopilot on connect and
    removed on disconnect.
    """

    def __init__(
        self,
        vehicle: int,
        autopilot: Autopilot,
        tap: WireTap,
        clock: Callable[[], float],
        register: Callable[[TcpClientLink], str],
        unregister: Callable[[str], None],
        signing: VehicleSigning | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.ap = autopilot
        self.tap = tap
        self.clock = clock
        self.register = register
        self.unregister = unregister
        self.signing = signing or VehicleSigning(None)
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.transport: asyncio.Transport | None = None
        self.name = ""
        self.seq = 0  # this channel's MAVLink sequence number

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.name = self.register(self)
        if not self.name:  # refused (too many clients): closed, never a link
            transport.close()
            return
        self.transport = transport  # type: ignore[assignment]
        self.signing.install(self.parser, self.name)

    def data_received(self, data: bytes) -> None:
        if self.transport is None:  # refused
            return
        dispatch(
            self.parser, data, self.ap, self.tap, self.vehicle, self.name, self.clock(),
            self.signing,
        )  # fmt: skip

    def send(self, msg: Message) -> None:
        """Encode and write; dropped (counted) while the client leaves too much unread."""
        if self.transport is None or self.transport.is_closing():
            return
        if self.transport.get_write_buffer_size() > MAX_TCP_BUFFERED:
            self.ap.counters["tcp_send_dropped"] += 1
            self.seq = (self.seq + 1) % 256  # a frame lost on the way used its number
            return
        buf = outgoing(
            msg, self.ap, self.tap, self.vehicle, self.name, self.clock(), self.seq, self.signing
        )
        self.seq = (self.seq + 1) % 256
        self.transport.write(buf)

    def connection_lost(self, exc: Exception | None) -> None:
        self.transport = None
        if self.name:
            self.unregister(self.name)
            self.signing.forget(self.name)
