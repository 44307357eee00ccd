"""A start-up failure for want of file descriptors, said as such (``ulimit -n``).

A process started under a low open-file limit fails where it opens its first descriptor
too many: a socket (``OSError`` EMFILE), or inside Zenoh's Rust code, which reports it as a
``zenoh.ZError`` text ("OS error 24"). Either way the operator is told the limit and what
to do, not shown a traceback.

In flight, a server out of descriptors sheds the clients it cannot serve with a
:class:`Spare` (:func:`shed`) rather than failing on every wake-up.
"""

from __future__ import annotations

import errno
import os
import resource
import socket

_EMFILE_TEXTS = (f"os error {errno.EMFILE}", os.strerror(errno.EMFILE).lower())


def out_of_descriptors(err: BaseException) -> bool:
    """Whether ``err`` says the process ran out of file descriptors."""
    if isinstance(err, OSError) and err.errno in (errno.EMFILE, errno.ENFILE):
        return True
    text = str(err).lower()
    return any(t in text for t in _EMFILE_TEXTS)


def describe(err: BaseException) -> str:
    """``err``'s text, and the open-file limit when it is why (one line)."""
    text = " ".join(str(err).split()) or type(err).__name__
    if not out_of_descriptors(err):
        return text
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    return (
        f"{text} (out of file descriptors: the open-file limit is {soft}, "
        f"hard {'unlimited' if hard == resource.RLIM_INFINITY else hard}; raise it, "
        "e.g. `ulimit -n 4096`)"
    )


def ensure(need: int) -> str | None:
    """Make the open-file limit at least ``need``: the soft limit is raised as far as the
    hard one allows. Returns why it cannot be (one line), or None. Run before anything is
    opened: below a few dozen descriptors Zenoh's runtime panics at start (PanicException
    "Failed to init rx", seen at 12 and 14) rather than failing cleanly."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY or soft >= need:
        return None
    if hard == resource.RLIM_INFINITY or hard >= need:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (need, hard))
            return None
        except (OSError, ValueError) as err:
            return f"the open-file limit is {soft} and could not be raised to {need}: {err}"
    return (
        f"the open-file limit is {soft} (hard {hard}): at least {need} are needed; raise "
        f"it (`ulimit -n {need}`, or LimitNOFILE= in a systemd unit)"
    )


OUT_OF_DESCRIPTORS = (errno.EMFILE, errno.ENFILE)


def open_file_limit() -> int:
    """This process's soft open-file limit (``ulimit -n``)."""
    return resource.getrlimit(resource.RLIMIT_NOFILE)[0]


def hard_file_limit() -> int:
    """The hard open-file limit (as high as the soft one may be raised; large if none)."""
    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    return 1 << 20 if hard == resource.RLIM_INFINITY else int(hard)


class Spare:
    """One descriptor held back (``/dev/null``), let go for a moment to shed a client."""

    def __init__(self) -> None:
        self.fd: int | None = None
        self.take()

    def take(self) -> bool:
        """Hold the spare again (False: no descriptor to be had now)."""
        if self.fd is None:
            try:
                self.fd = os.open(os.devnull, os.O_RDONLY | os.O_CLOEXEC)
            except OSError:
                return False
        return True

    def release(self) -> bool:
        """Let the spare go (False: it was not held)."""
        if self.fd is None:
            return False
        os.close(self.fd)
        self.fd = None
        return True


def shed(listening: socket.socket, spare: Spare) -> bool:
    """After ``accept`` on ``listening`` failed for want of descriptors: accept the waiting
    client on the spare's descriptor, close it and take the spare back. False: no spare to
    let go, or none was waiting (nothing accepted)."""
    if not spare.release():
        return False
    try:
        conn, _ = listening.accept()
    except OSError:
        spare.take()
        return False
    conn.close()
    spare.take()
    return True
