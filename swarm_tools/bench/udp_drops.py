"""Datagrams the kernel dropped on local UDP sockets (a full receive buffer), by port.

Read from ``/proc/net/udp`` (its ``drops`` column): the evidence that a link really lost
traffic, as opposed to a process deciding to ignore it.
"""

from __future__ import annotations

from pathlib import Path

PROC = Path("/proc/net/udp")


def parse(text: str) -> dict[int, int]:
    """Drops per local port in a ``/proc/net/udp`` text (summed over its sockets)."""
    out: dict[int, int] = {}
    for line in text.splitlines()[1:]:
        fields = line.split()
        if len(fields) < 13 or ":" not in fields[1]:
            continue
        port = int(fields[1].rsplit(":", 1)[1], 16)
        out[port] = out.get(port, 0) + int(fields[12])
    return out


def drops(ports: list[int]) -> dict[int, int]:
    """Drops so far on each of ``ports`` (0 for a port with no socket)."""
    found = parse(PROC.read_text()) if PROC.exists() else {}
    return {p: found.get(p, 0) for p in ports}
