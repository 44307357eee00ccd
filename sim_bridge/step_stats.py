"""Where a simulator step's time goes, for benchmarks (off unless a caller attaches it).

:class:`StepStats` is fed by :meth:`sim_bridge.fleet.Fleet.run` once per step: the step's wall
and thread-CPU duration, how late it started against its schedule (after a sleep: the
wake-up overshoot; after a late step: the catch-up), and the thread CPU spent between steps
(the event loop: incoming datagrams, pipes, timers). With ``gc=True`` it also times Python's
collections per generation (``gc.callbacks``). :meth:`StepStats.summary` is a plain dict (it
crosses a worker's pipe); :func:`table` prints it.
"""

from __future__ import annotations

import gc
import time
from typing import Any

MAX_SAMPLES = 200_000  # about an hour at 50 Hz; later steps are counted, not kept


def percentiles(xs: list[float], qs: tuple[float, ...] = (50, 90, 99)) -> list[float]:
    """Nearest-rank percentiles of ``xs`` (0.0 each when empty), then the maximum."""
    if not xs:
        return [0.0] * (len(qs) + 1)
    s = sorted(xs)
    return [s[min(len(s) - 1, int(q / 100 * len(s)))] for q in qs] + [s[-1]]


class StepStats:
    """Per-step samples of one fleet loop (seconds)."""

    def __init__(self, budget_s: float, gc_times: bool = False) -> None:
        self.budget = budget_s
        self.wall: list[float] = []
        self.cpu: list[float] = []
        self.lag: list[float] = []  # start − scheduled start
        self.slept: list[bool] = []  # the loop slept before this step
        self.between_cpu: list[float] = []  # thread CPU from the last step's end to this start
        self.late: list[bool] = []  # the next step was already due when this one ended
        self.gc_n = [0, 0, 0]
        self.gc_s = [0.0, 0.0, 0.0]
        self.gc_max = [0.0, 0.0, 0.0]
        self.gc_in_step = [0, 0, 0]  # collections that ran inside a step
        self._gc_t0 = 0.0
        self._in_step = False
        self._last_cpu_end: float | None = None
        if gc_times:
            gc.callbacks.append(self._on_gc)

    def close(self) -> None:
        """Stop timing collections."""
        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)

    def _on_gc(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._gc_t0 = time.perf_counter()
            return
        g = info["generation"]
        d = time.perf_counter() - self._gc_t0
        self.gc_n[g] += 1
        self.gc_s[g] += d
        self.gc_max[g] = max(self.gc_max[g], d)
        self.gc_in_step[g] += self._in_step

    def begin(self) -> float:
        """At a step's start: its thread CPU clock."""
        self._in_step = True
        return time.thread_time()

    def record(
        self, start: float, end: float, cpu0: float, scheduled: float, slept: bool, late: bool
    ) -> None:
        """One step: wall clock ``start``..``end`` (monotonic), CPU from ``cpu0``."""
        cpu1 = time.thread_time()
        self._in_step = False
        if len(self.wall) >= MAX_SAMPLES:
            return
        self.wall.append(end - start)
        self.cpu.append(cpu1 - cpu0)
        self.lag.append(start - scheduled)
        self.slept.append(slept)
        self.late.append(late)
        between = 0.0 if self._last_cpu_end is None else cpu0 - self._last_cpu_end
        self.between_cpu.append(between)
        self._last_cpu_end = cpu1

    def summary(self) -> dict[str, Any]:
        """Percentiles (p50, p90, p99, max, in ms) and what the late steps had in common."""
        ms = 1000.0
        overshoot = [lag for lag, s in zip(self.lag, self.slept, strict=True) if s]
        late_i = [i for i, x in enumerate(self.late) if x]
        b = self.budget
        off_cpu = [w - c for w, c in zip(self.wall, self.cpu, strict=True)]

        def share(pred: Any) -> float:
            return sum(1 for i in late_i if pred(i)) / max(len(late_i), 1)

        return {
            "steps": len(self.wall),
            "budget_ms": b * ms,
            "late": len(late_i),
            "wall_ms": [x * ms for x in percentiles(self.wall)],
            "cpu_ms": [x * ms for x in percentiles(self.cpu)],
            "preempted_ms": [x * ms for x in percentiles(off_cpu)],
            "overshoot_ms": [x * ms for x in percentiles(overshoot)],
            "between_cpu_ms": [x * ms for x in percentiles(self.between_cpu)],
            "steps_over_budget": sum(1 for w in self.wall if w > b) / max(len(self.wall), 1),
            # Of the late steps: the step itself ran past the budget (on CPU, or off it:
            # preempted), or it started late already (a catch-up after an earlier one).
            "late_cpu_over_budget": share(lambda i: self.cpu[i] > b),
            "late_preempted_5ms": share(lambda i: self.wall[i] - self.cpu[i] > 0.005),
            "late_started_late": share(lambda i: self.lag[i] > 0.002),
            "gc_n": list(self.gc_n),
            "gc_total_ms": [x * ms for x in self.gc_s],
            "gc_max_ms": [x * ms for x in self.gc_max],
            "gc_in_step": list(self.gc_in_step),
        }


def table(label: str, s: dict[str, Any]) -> str:
    """A few lines of text for one loop's :meth:`StepStats.summary`."""

    def row(name: str, key: str) -> str:
        p50, p90, p99, mx = s[key]
        return f"  {name:<22} {p50:7.2f} {p90:7.2f} {p99:7.2f} {mx:7.2f}"

    late = s["late"] / max(s["steps"], 1)
    lines = [
        f"{label}: {s['steps']} steps, budget {s['budget_ms']:.0f} ms, {100 * late:.1f} % late; "
        f"{100 * s['steps_over_budget']:.1f} % of steps longer than the budget",
        f"  {'ms':<22} {'p50':>7} {'p90':>7} {'p99':>7} {'max':>7}",
        row("step wall", "wall_ms"),
        row("step CPU", "cpu_ms"),
        row("step wall - CPU", "preempted_ms"),
        row("wake-up overshoot", "overshoot_ms"),
        row("CPU between steps", "between_cpu_ms"),
        f"  late steps: {100 * s['late_cpu_over_budget']:.0f} % had CPU > budget, "
        f"{100 * s['late_preempted_5ms']:.0f} % were off CPU > 5 ms, "
        f"{100 * s['late_started_late']:.0f} % started > 2 ms late",
        "  gc gen0/1/2: "
        + ", ".join(
            f"{n} ({t:.0f} ms, max {m:.2f} ms, {k} in a step)"
            for n, t, m, k in zip(
                s["gc_n"], s["gc_total_ms"], s["gc_max_ms"], s["gc_in_step"], strict=True
            )
        ),
    ]
    return "\n".join(lines)
