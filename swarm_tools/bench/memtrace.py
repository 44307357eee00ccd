"""Run a module under tracemalloc and write its memory growth as it runs.

    python -m swarm_tools.bench.memtrace --out trace.json [--every 30] -- swarm_tools.cli sim ...

The module runs as ``__main__`` with the arguments after ``--``; every ``--every`` seconds a
thread takes a snapshot and rewrites ``--out`` (JSON): per sample the time, RSS, traced
bytes, and the allocation sites (file:line) that grew most since the first sample (taken
``--every`` seconds in, once the program has started). Snapshots are taken in a forked
child: the program runs on meanwhile and its RSS does not hold them.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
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


Sites = dict[str, tuple[int, int]]  # file:line → (bytes, blocks)


def growth(first: Sites, now: Sites) -> list[dict[str, Any]]:
    """The :data:`TOP` sites whose traced size grew most from ``first`` to ``now``."""
    grew = sorted(now, key=lambda k: now[k][0] - first.get(k, (0, 0))[0], reverse=True)
    return [
        {"site": k, "kb": round(now[k][0] / 1024, 1),
         "grew_kb": round((now[k][0] - first.get(k, (0, 0))[0]) / 1024, 1), "count": now[k][1]}
        for k in grew[:TOP]
    ]  # fmt: skip


def sites_in_child() -> Sites:
    """Traced bytes per allocation site, from a snapshot taken in a forked child, so that the
    traced program is not stopped for the seconds a snapshot takes (a companion would miss
    its setpoints). The child imports and loads nothing (a lock another thread held at the
    fork would hang it) and answers through a pipe."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: only this thread exists; answer and leave at once
        try:
            os.close(r)
            gc.disable()  # a collection here would touch (copy) every page of the parent's
            snap = tracemalloc.take_snapshot()
            tracemalloc.stop()  # the child's own work is not the program's
            stats = snap.statistics("lineno")
            out = {str(x.traceback[0]): (x.size, x.count) for x in stats}
            os.write(w, json.dumps(out).encode())
        finally:
            os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        data = f.read()
    os.waitpid(pid, 0)
    return {k: (v[0], v[1]) for k, v in json.loads(data).items()} if data else {}


def sampler(out: Path, every: float) -> None:
    """Sample forever (a daemon thread), rewriting ``out`` after each sample."""
    t0 = time.monotonic()
    first: Sites | None = None
    samples: list[dict[str, Any]] = []
    while True:
        time.sleep(every)  # the reference is taken once the program has started
        rss, traced = rss_mb(), tracemalloc.get_traced_memory()[0] / 2**20
        now = sites_in_child()
        first = now if first is None else first
        samples.append({"t": round(time.monotonic() - t0, 1), "rss_mb": round(rss, 1),
                        "traced_mb": round(traced, 2), "top": growth(first, now)})  # fmt: skip
        out.write_text(json.dumps(samples, indent=1))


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
