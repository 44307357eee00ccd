"""Before anything starts: is every port the flight will hand out free?

A port taken by another program would otherwise surface late and vaguely (a companion
that never becomes ready, a simulator traceback); checked here, it is named at once.
"""

from __future__ import annotations

import socket
from collections import Counter


class PortBusyError(Exception):
    """A port the flight needs is taken (or cannot be bound); the message names it."""


def bind_error(protocol: str, host: str, port: int) -> OSError | None:
    """Try to bind ``protocol`` (``udp`` or ``tcp``) ``host:port``; the error, if any.

    TCP is probed with SO_REUSEADDR, as servers bind it: closed connections lingering in
    TIME_WAIT do not make a port busy, a listening socket does. UDP is probed without."""
    kind = socket.SOCK_DGRAM if protocol == "udp" else socket.SOCK_STREAM
    try:
        with socket.socket(socket.AF_INET, kind) as s:
            if kind == socket.SOCK_STREAM:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
    except OSError as err:
        return err
    return None


def check_free(ports: list[tuple[str, str, int, str]]) -> None:
    """Raise :class:`PortBusyError` for the first port given twice or not bindable now."""
    twice = [k for k, c in Counter((p, port) for p, _, port, _ in ports).items() if c > 1]
    if twice:
        proto, port = twice[0]
        users = [w for p, _, q, w in ports if (p, q) == (proto, port)]
        raise PortBusyError(f"{proto} port {port} is assigned twice: {' and '.join(users)}")
    for proto, host, port, who in ports:
        err = bind_error(proto, host, port)
        if err is not None:
            raise PortBusyError(
                f"{proto} port {host}:{port} ({who}) is not free: {err.strerror or err}"
            )
