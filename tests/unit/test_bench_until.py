"""map_until keeps the leading chunks finished by the deadline and ends the rest."""

from __future__ import annotations

import datetime as dt
import time

from swarm_tools.bench.until import deadline_at, map_until


def _slow(x: int) -> int:
    time.sleep(0.05 if x < 2 else 30.0)
    return x * x


def test_without_a_deadline_every_chunk_in_order() -> None:
    assert map_until(abs, [-3, 1, -2], 2) == [3, 1, 2]


def test_at_the_deadline_the_leading_finished_chunks_only() -> None:
    started = time.time()
    out = map_until(_slow, [0, 1, 2, 3], 1, deadline=time.time() + 5.0)
    assert out in ([], [0], [0, 1])  # [0, 1] unless spawning took 5 s: a prefix, never 2's
    assert time.time() - started < 25.0  # the 30 s chunks were ended, not awaited


def test_deadline_is_today_or_tomorrow_utc() -> None:
    now = dt.datetime(2026, 12, 16, 21, 40, tzinfo=dt.UTC)
    assert deadline_at("22:24", now) == dt.datetime(2026, 12, 16, 22, 24, tzinfo=dt.UTC).timestamp()
    assert deadline_at("21:00", now) == dt.datetime(2026, 12, 17, 21, 0, tzinfo=dt.UTC).timestamp()
    assert deadline_at(None, now) is None
