"""Freezing the start-up's objects out of the garbage collector's reach."""

from __future__ import annotations

import gc

from swarm_common.gc_tuning import freeze_after_start


def test_what_is_alive_at_the_start_is_frozen_and_later_garbage_still_collected() -> None:
    try:
        kept = [[k] for k in range(1000)]
        frozen = freeze_after_start()
        assert frozen >= len(kept) and gc.get_freeze_count() == frozen
        cycle: list[object] = []
        cycle.append(cycle)  # garbage only a collection frees
        del cycle
        assert gc.collect() >= 1  # what the loop allocates is collected as before
    finally:
        gc.unfreeze()
