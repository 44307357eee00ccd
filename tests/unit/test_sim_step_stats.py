"""The benchmark's step timing (percentiles, what the late steps had in common, collections)
and the run loop's pause between steps."""

from __future__ import annotations

import asyncio
import gc
import time

from sim_bridge.fleet import STOP_POLL, _pause
from sim_bridge.step_stats import StepStats, percentiles, table


def test_percentiles_are_nearest_rank_then_the_maximum() -> None:
    xs = [float(k) for k in range(1, 101)]
    assert percentiles(xs) == [51.0, 91.0, 100.0, 100.0]
    assert percentiles([]) == [0.0, 0.0, 0.0, 0.0]


def test_summary_sorts_late_steps_by_cause() -> None:
    st = StepStats(0.020)
    t = 0.0
    # (wall, cpu, lag, slept, late): on time, a long step on CPU, one off CPU, a catch-up.
    for wall, cpu, lag, slept, late in [
        (0.010, 0.010, 0.001, True, False),
        (0.030, 0.028, 0.001, True, True),
        (0.030, 0.012, 0.001, True, True),
        (0.010, 0.010, 0.015, False, False),
    ]:
        st.begin()
        st.record(t + lag, t + lag + wall, 0.0, t, slept, late)
        st.cpu[-1] = cpu  # the thread clock is real; the case wants these figures
        t += 0.020
    s = st.summary()
    assert s["steps"] == 4 and s["late"] == 2
    assert s["late_cpu_over_budget"] == 0.5 and s["late_preempted_5ms"] == 0.5
    assert s["late_started_late"] == 0.0
    assert round(s["overshoot_ms"][-1], 6) == 1.0  # only the steps after a sleep
    assert round(s["steps_over_budget"], 2) == 0.5
    assert "50.0 % late" in table("loop", s)


def test_collections_are_timed_per_generation_until_closed() -> None:
    st = StepStats(0.020, gc_times=True)
    gc.collect(0)
    gc.collect(2)
    st.close()
    gc.collect(0)
    assert st.gc_n[0] >= 1 and st.gc_n[2] >= 1 and st.gc_n[0] < 10
    assert st._on_gc not in gc.callbacks


def test_pause_sleeps_until_the_time_or_a_stop() -> None:
    async def run() -> tuple[float, float]:
        stop = asyncio.Event()
        t0 = time.monotonic()
        await _pause(t0 + 0.03, stop)
        slept = time.monotonic() - t0
        asyncio.get_running_loop().call_later(0.01, stop.set)
        t1 = time.monotonic()
        await _pause(t1 + 60.0, stop)  # a minute-long step of a slow simulation
        return slept, time.monotonic() - t1

    slept, stopped = asyncio.run(run())
    assert slept >= 0.03 and stopped < 0.01 + STOP_POLL + 5.0  # not the minute
