"""A pool of seeded chunks that stops at a wall-clock deadline, keeping what finished.

Long offline tables (obstacles, formation quality) must end by a given time on a shared
host: :func:`map_until` runs the chunks in order on ``workers`` spawned processes and, at
``deadline``, returns the leading chunks that finished (so the seeds kept are 0, 1, …
without a hole) and ends the rest.
"""

from __future__ import annotations

import datetime as dt
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from typing import TypeVar

A = TypeVar("A")
R = TypeVar("R")


def map_until(
    fn: Callable[[A], R], jobs: Sequence[A], workers: int, deadline: float | None = None
) -> list[R]:
    """``fn`` over ``jobs`` (results in order); with a ``deadline`` (``time.time()``
    seconds), only the leading results ready by then."""
    out: list[R] = []
    with mp.get_context("spawn").Pool(workers) as pool:  # leaving it ends what still runs
        pending = [pool.apply_async(fn, (job,)) for job in jobs]
        for result in pending:
            wait = None if deadline is None else max(deadline - time.time(), 0.0)
            try:
                out.append(result.get(timeout=wait))
            except mp.TimeoutError:
                break
    return out


def deadline_at(hhmm: str | None, now: dt.datetime | None = None) -> float | None:
    """``HH:MM`` UTC today (tomorrow if already past) as ``time.time()`` seconds."""
    if hhmm is None:
        return None
    now = now or dt.datetime.now(dt.UTC)
    hour, minute = (int(x) for x in hhmm.split(":"))
    at = now.replace(hour=hour, minute=minute, second=0, microsecond=0)
    if at <= now:
        at += dt.timedelta(days=1)
    return at.timestamp()
