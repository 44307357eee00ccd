"""Zenoh's own runtime threads (the ``zenoh.threads`` setting), chosen before Zenoh starts.

Zenoh 1.x runs its work on five tokio runtimes (``app``, ``acc``, ``tx``, ``rx``, ``net``;
``commons/zenoh-runtime``), sized by the ``ZENOH_RUNTIME`` environment variable (a RON map
of runtime → ``worker_threads`` / ``max_blocking_threads`` / ``handover``), read once, when
the process first uses a runtime. A TCP or TLS socket is registered with the reactor of the
runtime that made it: ``acc`` for an accepted link, ``net`` for a dialed one, while the
link's reader runs on ``rx`` (two workers by default). So by default every sample wakes two
threads (the reactor's, then an ``rx`` worker, which often wakes the other to steal): the
cost of a companion's Zenoh threads at 480 lone samples per second
(docs/benchmarks/README.md, issue 14 §2). ``lean`` hands ``acc`` and ``net`` over to ``rx``:
a sample wakes an ``rx`` worker, which reads it where it was heard. ``rx`` keeps its two
workers (one would save about a tenth more but let one blocked step hold every link).
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from typing import Literal

RUNTIME_ENV = "ZENOH_RUNTIME"  # zenoh-runtime's ZENOH_RUNTIME_ENV
Threads = Literal["lean", "zenoh"]
LEAN = "(acc: (handover: rx), net: (handover: rx))"


def runtime_spec(threads: Threads) -> str | None:
    """The ``ZENOH_RUNTIME`` value for ``threads`` (None: Zenoh's own defaults)."""
    return LEAN if threads == "lean" else None


def choose_threads(threads: Threads, environ: MutableMapping[str, str] | None = None) -> str | None:
    """Set ``ZENOH_RUNTIME`` in ``environ`` (the process's by default) for ``threads``,
    before the first Zenoh session opens; a value already set there (the user's) is kept.
    Returns the value in effect (None: Zenoh's defaults)."""
    env = os.environ if environ is None else environ
    if RUNTIME_ENV in env:
        return env[RUNTIME_ENV]
    spec = runtime_spec(threads)
    if spec is not None:
        env[RUNTIME_ENV] = spec
    return spec
