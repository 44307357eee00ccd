"""Measuring a link: K datagrams from one host to another; the loss and the one-way delays.

Both ends run in their own namespace (``python -m swarm_tools.netbed.probe send|recv``) on
one machine, so they share ``CLOCK_MONOTONIC``: each datagram carries its send time and the
receiver's delay is exact. The sender uses a connected UDP socket (its IPv4 identification
increments per datagram, as on the swarm's TCP links; see :mod:`swarm_tools.netbed.impair`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import select
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np

from swarm_tools.netbed.ip import in_netns

_FMT = "!Id"  # sequence, send time (monotonic s)


@dataclass(frozen=True)
class ProbeResult:
    sent: int
    received: int
    delays_ms: list[float]

    @property
    def loss(self) -> float:
        return 1.0 - self.received / self.sent if self.sent else float("nan")

    def delay_ms(self, q: float) -> float:
        return float(np.percentile(self.delays_ms, q)) if self.delays_ms else float("nan")

    def line(self) -> str:
        return (
            f"sent {self.sent}, received {self.received}, loss {self.loss:.3f}; one-way delay "
            f"p50 {self.delay_ms(50):.2f} ms, p95 {self.delay_ms(95):.2f} ms, "
            f"p99 {self.delay_ms(99):.2f} ms, "
            f"max {self.delay_ms(100):.2f} ms"
        )


def send(host: str, port: int, count: int, interval: float) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect((host, port))
        for k in range(count):
            s.send(struct.pack(_FMT, k, time.monotonic()).ljust(64, b"\0"))
            time.sleep(interval)


def send_tcp(host: str, port: int, count: int, interval: float) -> None:
    with socket.create_connection((host, port), timeout=10.0) as s:
        for k in range(count):
            s.sendall(struct.pack(_FMT, k, time.monotonic()).ljust(64, b"\0"))
            time.sleep(interval)


def receive_tcp(port: int, idle: float) -> dict[str, list[float]]:
    """One connection's 64-byte records until it closes or is idle for ``idle`` s."""
    seqs: list[float] = []
    delays: list[float] = []
    with socket.socket() as srv:
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind(("127.0.0.1", port))
        srv.listen(1)
        print("ready", flush=True)
        srv.settimeout(30.0)
        conn, _ = srv.accept()
        conn.settimeout(idle)
        buf = b""
        with conn, contextlib.suppress(TimeoutError, OSError):
            while data := conn.recv(65536):
                now = time.monotonic()
                buf += data
                while len(buf) >= 64:
                    k, at = struct.unpack_from(_FMT, buf)
                    buf = buf[64:]
                    seqs.append(k)
                    delays.append((now - at) * 1000.0)
    return {"seqs": seqs, "delays_ms": delays}


def receive(port: int, idle: float, until: int | None = None) -> dict[str, list[float]]:
    """Datagrams until ``idle`` s after the file descriptor ``until`` (the sender's end: the
    probe closes this receiver's stdin) reached its end; without it, until none came for
    ``idle`` s. Their sequence numbers and delays. A slow sender start loses nothing."""
    seqs: list[float] = []
    delays: list[float] = []
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", port))
        print("ready", flush=True)
        watch: list[int] = [s.fileno()] if until is None else [s.fileno(), until]
        end = None if until is None else math.inf  # monotonic s: stop then
        while True:
            wait = idle if end is None else min(end - time.monotonic(), 60.0)
            ready, _, _ = select.select(watch, [], [], max(0.0, wait))
            if not ready and (end is None or time.monotonic() >= end):
                break
            if until is not None and until in ready and not os.read(until, 1):
                watch, end = [s.fileno()], time.monotonic() + idle
            if s.fileno() in ready:
                data = s.recv(2048)
                now = time.monotonic()
                if len(data) >= struct.calcsize(_FMT):
                    k, at = struct.unpack_from(_FMT, data)
                    seqs.append(k)
                    delays.append((now - at) * 1000.0)
    return {"seqs": seqs, "delays_ms": delays}


def probe(
    src_netns: str,
    dst_netns: str,
    dst: str,
    port: int,
    count: int,
    interval: float = 0.001,
    tcp_to: int | None = None,
) -> ProbeResult:
    """Send ``count`` datagrams from ``src_netns`` to ``dst:port`` in ``dst_netns``; with
    ``tcp_to``, 64-byte records over TCP to ``dst:port``, a relay in front of a receiver on
    ``dst_netns``'s loopback port ``tcp_to`` (TCP hides loss: only the delays count)."""
    me = [sys.executable, "-m", "swarm_tools.netbed.probe"]
    tcp = "-tcp" if tcp_to is not None else ""
    idle = (3.0 if tcp else 0.5) + interval  # TCP: the sender's close ends it first
    rx_port = tcp_to if tcp_to is not None else port
    with subprocess.Popen(
        in_netns(dst_netns, [*me, f"recv{tcp}", "--port", str(rx_port), "--idle", f"{idle}"]),
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    ) as rx:  # fmt: skip
        assert rx.stdout is not None and rx.stdin is not None
        rx.stdout.readline()  # "ready"
        args = [f"send{tcp}", "--host", dst, "--port", str(port), "--count", str(count)]
        try:
            subprocess.run(in_netns(src_netns, [*me, *args, "--interval", f"{interval}"]),
                           check=True)  # fmt: skip
        finally:
            rx.stdin.close()  # the UDP receiver's signal: the sender is done
        got = json.loads(rx.stdout.read() or "{}")
    seqs = set(got.get("seqs", []))
    return ProbeResult(count, len(seqs), list(got.get("delays_ms", [])))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_tools.netbed.probe")
    p.add_argument("role", choices=["send", "recv", "send-tcp", "recv-tcp"])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--count", type=int, default=1000)
    p.add_argument("--interval", type=float, default=0.001)
    p.add_argument("--idle", type=float, default=1.0)
    p.add_argument("--no-stdin", action="store_true", help="recv: end when idle, not at EOF")
    a = p.parse_args(argv)
    if a.role == "send":
        send(a.host, a.port, a.count, a.interval)
    elif a.role == "send-tcp":
        send_tcp(a.host, a.port, a.count, a.interval)
    else:
        if a.role == "recv-tcp":
            got = receive_tcp(a.port, a.idle)
        else:
            got = receive(a.port, a.idle, None if a.no_stdin else sys.stdin.fileno())
        print(json.dumps(got))
    return 0


if __name__ == "__main__":
    sys.exit(main())
