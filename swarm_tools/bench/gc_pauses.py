"""Run a module with every garbage collection's pause recorded (``gc.callbacks``).

    python PATH/gc_pauses.py OUT.json -m MODULE [ARGS...]
    python -m swarm_tools.bench.gc_pauses OUT.json -m MODULE [ARGS...]

Standard library only, so that a baseline checkout's companion can run under it by path
(``COMPANION_PROFILE="…/gc_pauses.py OUT.json"`` for :mod:`.companion_cpu`). ``{pid}`` in
OUT is replaced by the process id. When the module returns (a companion after SIGTERM),
OUT gets, per generation, the collections and their pauses (``time.perf_counter``, ms:
count, p50, p99, max, total) over the whole run and from ``GC_PAUSES_AFTER`` s on (default
20: the loop without the start-up), the frozen objects and the objects tracked at the end.
"""

from __future__ import annotations

import gc
import json
import os
import runpy
import sys
import time
from typing import Any

_started: list[float] = [0.0]
pauses: list[tuple[float, int, float]] = []  # (s since start, generation, ms)
_T0 = time.perf_counter()


def _on_gc(phase: str, info: dict[str, Any]) -> None:
    now = time.perf_counter()
    if phase == "start":
        _started[0] = now
    else:
        pauses.append((now - _T0, int(info["generation"]), (now - _started[0]) * 1e3))


def _stats(ms: list[float]) -> dict[str, float]:
    v = sorted(ms)
    if not v:
        return {"count": 0}
    return {
        "count": len(v), "p50": round(v[len(v) // 2], 3),
        "p99": round(v[min(len(v) - 1, int(0.99 * len(v)))], 3), "max": round(v[-1], 3),
        "total": round(sum(v), 2),
    }  # fmt: skip


def report(wall_s: float, after: float) -> dict[str, Any]:
    """What was recorded: per generation over the whole run (``all``) and from ``after`` s
    on (``steady``: the loop, without the imports and the warm-up)."""
    return {
        "wall_s": round(wall_s, 1),
        "cwd": os.getcwd(),
        "steady_after_s": after,
        "all": {str(g): _stats([ms for _, k, ms in pauses if k == g]) for g in range(3)},
        "steady": {
            str(g): _stats([ms for t, k, ms in pauses if k == g and t >= after]) for g in range(3)
        },
        "frozen": gc.get_freeze_count(),
        "tracked": len(gc.get_objects()),
        "thresholds": list(gc.get_threshold()),
    }


def main() -> None:
    if len(sys.argv) < 4 or sys.argv[2] != "-m":
        sys.exit(__doc__)
    out, module = sys.argv[1].replace("{pid}", str(os.getpid())), sys.argv[3]
    here = os.path.dirname(os.path.abspath(__file__))
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != here]  # run by path
    gc.callbacks.append(_on_gc)
    start = time.monotonic()
    sys.argv = [module, *sys.argv[4:]]
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except SystemExit:
        pass
    finally:
        with open(out, "w") as f:
            after = float(os.environ.get("GC_PAUSES_AFTER", "20"))
            json.dump(report(time.monotonic() - start, after), f, indent=1)


if __name__ == "__main__":
    main()
