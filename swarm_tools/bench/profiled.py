"""Run a module under cProfile on the main thread's CPU time, for a window set by signals.

    python -m swarm_tools.bench.profiled OUT.prof -m MODULE [ARGS...]

``SIGUSR1`` starts (or restarts) the profile, ``SIGUSR2`` stops it and writes it to
``OUT.prof``: a benchmark profiles its measurement window only, not the start-up. The clock
is ``time.thread_time``: what the loop costs in CPU, not in wall time (on a shared machine
wall time counts the waits for a core too).
"""

from __future__ import annotations

import cProfile
import runpy
import signal
import sys
import time
from types import FrameType


def main() -> None:
    if len(sys.argv) < 4 or sys.argv[2] != "-m":
        sys.exit(__doc__)
    out, module = sys.argv[1], sys.argv[3]
    prof = cProfile.Profile(time.thread_time)

    def start(_sig: int, _frame: FrameType | None) -> None:
        prof.disable()
        prof.clear()
        prof.enable()

    def stop(_sig: int, _frame: FrameType | None) -> None:
        prof.disable()
        prof.dump_stats(out)

    signal.signal(signal.SIGUSR1, start)
    signal.signal(signal.SIGUSR2, stop)
    sys.argv = [module, *sys.argv[4:]]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
