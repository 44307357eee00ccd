"""Freezing the start-up's objects out of the garbage collector's reach."""

from __future__ import annotations

import gc

import pytest

from swarm_common import gc_tuning
from swarm_common.gc_tuning import freeze_after_start


def test_what_is_alive_at_the_start_is_frozen_and_later_garbage_still_collected(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(gc_tuning, "_done", False)
    try:
        kept = [[k] for k in range(1000)]
        frozen = freeze_after_start()
        assert frozen >= len(kept) and gc.get_freeze_count() >= len(kept)
        cycle: list[object] = []
        cycle.append(cycle)  # garbage only a collection frees
        del cycle
        assert gc.collect() >= 1  # what the loop allocates is collected as before
        later = [[k] for k in range(1000)]
        # Once a process: a packed companion's later call freezes nothing more.
        assert freeze_after_start() < frozen + len(later)
    finally:
        gc.unfreeze()
