"""Run a companion with the CPU time of its loop's sections counted, for a window set by
signals.

    python -m swarm_tools.bench.sections OUT.json -m MODULE [ARGS...]

Each section in :data:`SECTIONS` (a method or function of the daemon, the bus or the
MAVLink driver) is wrapped to add the calling thread's CPU time (``time.thread_time_ns``)
and a call count. ``SIGUSR1`` starts the window, ``SIGUSR2`` ends it and writes OUT.json:
the window's wall time, the main thread's CPU time, and per section its CPU seconds and
calls. Unlike cProfile it times only these ~20 calls (a few µs a tick of its own), so the
figures are the unprofiled process's, in the order of magnitude; nested sections overlap
(``tick`` contains ``_plan``).
"""

from __future__ import annotations

import functools
import importlib
import json
import runpy
import signal
import sys
import threading
import time
from collections import Counter
from types import FrameType
from typing import Any

SECTIONS = {  # module: names (Class.method or function) wrapped in that module
    "companion.daemon": [
        "Companion.tick", "Companion._between_ticks", "Companion._urgent",
        "Companion._telemetry_between_ticks", "Companion._plan", "Companion._publish",
        "Companion._fly", "Companion._record", "take_in", "flight_step", "own_state",
        "select.select",
    ],
    "companion.bus.zenoh_bus": ["SwarmBus.poll_states", "SwarmBus.take", "SwarmBus.publish_state"],
    "companion.autopilot.mavlink_driver": [
        "MavlinkDriver.poll", "MavlinkDriver.receive", "MavlinkDriver.send_velocity",
    ],
    "companion.tick_log": ["TickLog.write"],
}  # fmt: skip

cpu_ns: Counter[str] = Counter()
calls: Counter[str] = Counter()


def _wrap(owner: Any, name: str, label: str) -> None:
    real = getattr(owner, name, None)
    if real is None:  # not in this tree (an older checkout)
        return

    @functools.wraps(real)
    def timed(*args: Any, **kw: Any) -> Any:
        t0 = time.thread_time_ns()
        try:
            return real(*args, **kw)
        finally:
            cpu_ns[label] += time.thread_time_ns() - t0
            calls[label] += 1

    setattr(owner, name, timed)


def install() -> None:
    """Wrap every section of :data:`SECTIONS`."""
    for module_name, names in SECTIONS.items():
        module = importlib.import_module(module_name)
        for dotted in names:
            owner_name, _, attr = dotted.rpartition(".")
            owner = getattr(module, owner_name) if owner_name else module
            label = attr if owner_name in ("", "Companion", "select") else dotted
            _wrap(owner, attr, label)


def _main_cpu() -> float:
    main = threading.main_thread().ident
    assert main is not None
    return time.clock_gettime(time.pthread_getcpuclockid(main))


def main() -> None:
    if len(sys.argv) < 4 or sys.argv[2] != "-m":
        sys.exit(__doc__)
    out, module = sys.argv[1], sys.argv[3]
    install()
    start: dict[str, Any] = {}

    def begin(_sig: int, _frame: FrameType | None) -> None:
        start.update(wall=time.monotonic(), main=_main_cpu(), cpu=Counter(cpu_ns),
                     calls=Counter(calls))  # fmt: skip

    def end(_sig: int, _frame: FrameType | None) -> None:
        if not start:
            return
        result = {
            "window_s": time.monotonic() - start["wall"],
            "main_cpu_s": _main_cpu() - start["main"],
            "sections": {
                k: {"cpu_s": (v - start["cpu"][k]) / 1e9, "calls": calls[k] - start["calls"][k]}
                for k, v in cpu_ns.items()
            },
        }
        with open(out, "w", encoding="utf-8") as f:
            json.dump(result, f, indent=1)

    signal.signal(signal.SIGUSR1, begin)
    signal.signal(signal.SIGUSR2, end)
    sys.argv = [module, *sys.argv[4:]]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


def table(result: dict[str, Any]) -> list[str]:
    """The window's sections as lines: % of one core, calls a second, µs a call."""
    w = result["window_s"]
    lines = [f"main thread: {100 * result['main_cpu_s'] / w:.2f} % of one core over {w:.1f} s"]
    rows = sorted(result["sections"].items(), key=lambda kv: -kv[1]["cpu_s"])
    for name, s in rows:
        per = 1e6 * s["cpu_s"] / max(s["calls"], 1)
        lines.append(
            f"{name:28s} {100 * s['cpu_s'] / w:6.2f} %  {s['calls'] / w:7.1f}/s  {per:8.1f} µs/call"
        )
    return lines


if __name__ == "__main__":
    main()
