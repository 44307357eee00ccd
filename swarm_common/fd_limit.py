"""A start-up failure for want of file descriptors, said as such (``ulimit -n``).

A process started under a low open-file limit fails where it opens its first descriptor
too many: a socket (``OSError`` EMFILE), or inside Zenoh's Rust code, which reports it as a
``zenoh.ZError`` text ("OS error 24"). Either way the operator is told the limit and what
to do, not shown a traceback.
"""

from __future__ import annotations

import errno
import os
import resource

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
