"""Packed hosting for rehearsals: one process runs K companions, each on its own thread.

Each is the same :class:`~companion.daemon.Companion` a separate process runs, built by
:func:`~companion.runtime.build_companion` from its own file: its own autopilot link, its
own Zenoh session (identity, keys, access rules) and its own state. Only the interpreter is
shared (the GIL interleaves their ticks). Separate processes stay the deployment; this
lets one machine rehearse a fleet bigger than it holds as processes.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable

from companion.config import CompanionConfig
from companion.daemon import Companion
from swarm_common.gc_tuning import freeze_after_start

log = logging.getLogger("companion.packed")

Build = Callable[[CompanionConfig, int], Companion]


def build_all(members: list[tuple[CompanionConfig, int]], build: Build) -> list[Companion]:
    """Every member's companion; if one cannot be built, the ones built are closed and the
    error (OSError or ValueError) raised."""
    built: list[Companion] = []
    try:
        for cfg, vehicle in members:
            built.append(build(cfg, vehicle))
    except BaseException:
        for companion in built:
            companion.shutdown()
        raise
    return built


def run_all(companions: list[Companion], stop: threading.Event) -> None:
    """Run every companion on its own thread until ``stop``; each shuts itself down."""
    threads = [
        threading.Thread(target=c.run, args=(stop,), name=c.name, daemon=True) for c in companions
    ]
    freeze_after_start()  # once for all: each member's loop, on a thread, leaves it to us
    for t in threads:
        t.start()
    log.info("packed: %d companions, %s", len(companions), process_usage())
    for t in threads:
        while t.is_alive():  # a timed join: the main thread stays free for signals
            t.join(0.5)


def process_usage() -> str:
    """This process's threads and resident memory, as the kernel reports them."""
    try:
        with open(f"/proc/{os.getpid()}/status") as f:
            fields = dict(line.split(":", 1) for line in f if ":" in line)
        return f"{fields['Threads'].strip()} threads, RSS {fields['VmRSS'].strip()}"
    except (OSError, KeyError):
        return "usage unknown"
