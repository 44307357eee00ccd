"""Sockets in another network namespace, from one process: ``setns(2)`` around ``socket()``.

A socket stays in the namespace it was created in, whatever the thread does afterwards, so a
single process can own sockets on every host of the bed: :func:`entered` moves the calling
thread into ``/var/run/netns/NAME`` (what ``ip netns add`` makes) and back. Python 3.11 has no
``os.setns``; libc's is called through ctypes. Root only (CAP_SYS_ADMIN).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
from collections.abc import Iterator

CLONE_NEWNET = 0x40000000
NETNS_DIR = "/var/run/netns"
_libc = ctypes.CDLL(None, use_errno=True)


def setns(fd: int, nstype: int = CLONE_NEWNET) -> None:
    """The calling thread joins the namespace open at ``fd`` (:class:`OSError` if it cannot)."""
    if _libc.setns(fd, nstype) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"setns: {os.strerror(err)}")


@contextlib.contextmanager
def entered(netns: str | None) -> Iterator[None]:
    """The calling thread in network namespace ``netns`` inside the block (None: stays)."""
    if netns is None:
        yield
        return
    home = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
    try:
        target = os.open(os.path.join(NETNS_DIR, netns), os.O_RDONLY)
        try:
            setns(target)
        finally:
            os.close(target)
        try:
            yield
        finally:
            setns(home)
    finally:
        os.close(home)
