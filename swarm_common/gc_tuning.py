"""The garbage collector after a long-running process has started.

A companion (or the simulator) imports numba, zenoh, pymavlink and numpy and builds its
kernels before its loop: hundreds of thousands of objects that live as long as the process.
Each full (generation 2) collection would walk them all again, a pause of milliseconds in
the middle of a control period. :func:`freeze_after_start` collects once, then moves every
object alive into the permanent generation (:func:`gc.freeze`): later collections walk only
what the loop itself allocates. Objects frozen are never freed (they are the process's own
modules, caches and kernels); reference counting still frees everything else at once.
"""

from __future__ import annotations

import gc


def freeze_after_start() -> int:
    """Collect, then freeze every object alive; returns how many are frozen (now exempt
    from collection). Call once the start-up (imports, warm-up) is over; calling again
    freezes what was allocated since."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
