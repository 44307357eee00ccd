"""Run a module under tracemalloc and write its memory growth as it runs.

    python -m swarm_tools.bench.memtrace --out trace.json [--every 30] -- swarm_tools.cli sim ...

The module runs as ``__main__`` with the arguments after ``--``; every ``--every`` seconds a
thread takes a snapshot and rewrites ``--out`` (JSON): per sample the time, RSS, traced
bytes, and the allocation sites (file:line) that grew most since the first sample (taken
``--every`` seconds in, once the program has started).
"""

from __future__ import annotations

import argparse
import json
import runpy
import sys
import threading
import time
import tracemalloc
from pathlib import Path
from typing import Any

TOP = 15


def rss_mb() -> float:
    """This process's resident set in MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def growth(first: tracemalloc.Snapshot, now: tracemalloc.Snapshot) -> list[dict[str, Any]]:
    """The :data:`TOP` sites whose traced size grew most from ``first`` to ``now``."""
    stats = now.compare_to(first, "lineno")
    stats.sort(key=lambda s: s.size_diff, reverse=True)
    return [
        {"site": str(s.traceback[0]), "kb": round(s.size / 1024, 1),
         "grew_kb": round(s.size_diff / 1024, 1), "count": s.count}
        for s in stats[:TOP]
    ]  # fmt: skip


def sampler(out: Path, every: float) -> None:
    """Sample forever (a daemon thread), rewriting ``out`` after each sample."""
    t0 = time.monotonic()
    time.sleep(every)  # the reference is taken once the program has started
    first = tracemalloc.take_snapshot()
    samples: list[dict[str, Any]] = []
    while True:
        snap = first if not samples else tracemalloc.take_snapshot()
        samples.append({"t": round(time.monotonic() - t0, 1), "rss_mb": round(rss_mb(), 1),
                        "traced_mb": round(tracemalloc.get_traced_memory()[0] / 2**20, 2),
                        "top": growth(first, snap)})  # fmt: skip
        out.write_text(json.dumps(samples, indent=1))
        time.sleep(every)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    cut = argv.index("--") if "--" in argv else len(argv)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="JSON file rewritten after each sample")
    p.add_argument("--every", type=float, default=30.0, help="seconds between samples")
    args = p.parse_args(argv[:cut])
    target = argv[cut + 1 :]
    if not target:
        p.error("give the module to run after --")
    tracemalloc.start(1)
    threading.Thread(target=sampler, args=(Path(args.out), args.every), daemon=True).start()
    sys.argv = target
    runpy.run_module(target[0], run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
