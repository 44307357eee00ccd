"""CPU per physics step of one simulator process, unpaced (issue 14 §4).

    python -m swarm_tools.bench.sim_step_cpu [--vehicles 244] [--steps 250] [--kernel]
        [--baseline-src TREE [--rounds 3]]

A fleet of the PX4 persona (wire tap off) is started and stepped as fast as it goes: 100
steps of warm-up, then ``--steps`` measured. Without ``--kernel`` every link's socket is
swapped for a counter, so the figure is the simulator's Python alone; with it the frames go
out through the kernel to a sink process on every port. Reported: CPU per step, frames per
step, CPU per frame. It imports nothing but ``sim_bridge``, so an older tree can be measured
with this file: ``PYTHONPATH=/tmp/old python swarm_tools/bench/sim_step_cpu.py`` (A/B in one
run; a shared host moves the figures by tens of per cent, the ratio less). Ports
``--base-port``..+499 on 127.0.0.1 (the simulator) and 127.0.0.2 (the sink).

``--baseline-src TREE`` does that A/B itself: ``--rounds`` times, this tree's simulator and
TREE's (a checkout, e.g. ``git worktree add /tmp/base COMMIT``) take turns, each leg a fresh
process running this file with that tree first on ``PYTHONPATH``; every leg's line, then
each tree's CPU per step and the ratio of the means (this tree ÷ TREE).
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing as mp
import os
import re
import selectors
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from sim_bridge.config import FleetConfig
from sim_bridge.fleet import Fleet

SIM_ADDR, SINK_ADDR = "127.0.0.1", "127.0.0.2"


class _Counter:
    """Stands in for a link's socket and transport: counts what would be sent."""

    sent = 0

    def sendto(self, buf: bytes, addr: Any) -> None:
        _Counter.sent += 1

    def is_closing(self) -> bool:
        return False

    def get_write_buffer_size(self) -> int:
        return 0


def _sink(ports: list[int], stop: Any, counts: Any) -> None:
    sel = selectors.DefaultSelector()
    for port in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.bind((SINK_ADDR, port))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
    n = 0
    while not stop.is_set():
        for key, _ in sel.select(timeout=0.05):
            sock: socket.socket = key.fileobj  # type: ignore[assignment]
            try:
                while True:
                    sock.recv(4096)
                    n += 1
            except BlockingIOError:
                pass
        counts.value = n


async def _measure(n: int, steps: int, base: int, counts: Any | None) -> dict[str, float]:
    cfg = FleetConfig(
        vehicles=n, persona="px4", ready_after=0.0, tap={"capacity": 0},
        ports={"bind": SIM_ADDR, "host": SINK_ADDR, "api_local": base, "api_remote": base,
               "gcs_local": base + 250, "gcs_remote": base + 499},
    )  # fmt: skip
    fleet = Fleet(cfg, log=lambda s: None)
    await fleet.start()
    real = list(fleet._transports)
    if counts is None:
        for v in fleet.vehicles:
            for link in v.links.values():
                link.transport = _Counter()  # type: ignore[assignment]
                if hasattr(link, "sock"):  # older trees sent through the transport only
                    link.sock = _Counter()  # type: ignore[assignment]
    for _ in range(100):
        fleet.step()
        await asyncio.sleep(0)
    await asyncio.sleep(0.3)
    sent0 = _Counter.sent if counts is None else counts.value
    cpu0 = time.process_time()
    for _ in range(steps):
        fleet.step()
        await asyncio.sleep(0)
    cpu = time.process_time() - cpu0
    await asyncio.sleep(0.3)
    frames = ((_Counter.sent if counts is None else counts.value) - sent0) / steps
    for t in real:
        t.close()
    await asyncio.sleep(0)
    return {"cpu_ms_per_step": 1000 * cpu / steps, "frames_per_step": frames,
            "cpu_us_per_frame": 1e6 * cpu / steps / max(frames, 1.0)}  # fmt: skip


def _leg(tree: Path, n: int, steps: int, base: int, kernel: bool) -> dict[str, float]:
    """One measurement in a fresh process with ``tree``'s ``sim_bridge``; its figures."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--vehicles", str(n), "--steps",
           str(steps), "--base-port", str(base)] + (["--kernel"] if kernel else [])  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(tree)}
    line = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return {k: float(v) for k, v in re.findall(r"(\w+)=([\d.]+)", line)}


def _against_baseline(
    baseline: Path, rounds: int, n: int, steps: int, base: int, kernel: bool
) -> None:
    """This tree and ``baseline`` taking turns, ``rounds`` times; the ratio printed."""
    legs = {"current": Path(__file__).resolve().parents[2], "baseline": baseline.resolve()}
    cpu: dict[str, list[float]] = {k: [] for k in legs}
    for _ in range(rounds):
        for name, tree in legs.items():
            r = _leg(tree, n, steps, base, kernel)
            cpu[name].append(r["cpu_ms_per_step"])
            print(
                f"{name:>8}: cpu_ms_per_step={r['cpu_ms_per_step']:.3f} "
                f"frames_per_step={r['frames_per_step']:.1f} "
                f"cpu_us_per_frame={r['cpu_us_per_frame']:.2f}",
                flush=True,
            )
    for name, tree in legs.items():
        print(f"{name} ({tree}): {', '.join(f'{c:.2f}' for c in cpu[name])} ms a step")
    print(f"current / baseline CPU per step: {sum(cpu['current']) / sum(cpu['baseline']):.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=244)
    ap.add_argument("--steps", type=int, default=250)
    ap.add_argument("--kernel", action="store_true", help="send for real, to a sink process")
    ap.add_argument("--base-port", type=int, default=24500)
    ap.add_argument("--baseline-src", type=Path, help="A/B against this tree's simulator")
    ap.add_argument("--rounds", type=int, default=3, help="A/B rounds (with --baseline-src)")
    args = ap.parse_args()
    n, base = args.vehicles, args.base_port
    if args.baseline_src is not None:
        _against_baseline(args.baseline_src, args.rounds, n, args.steps, base, args.kernel)
        return
    if not args.kernel:
        r = asyncio.run(_measure(n, args.steps, base, None))
    else:
        ctx = mp.get_context("spawn")
        stop, counts = ctx.Event(), ctx.Value("q", 0, lock=False)
        ports = [base + i for i in range(n)] + [base + 499]
        sink = ctx.Process(target=_sink, args=(ports, stop, counts))
        sink.start()
        time.sleep(1.0)
        try:
            r = asyncio.run(_measure(n, args.steps, base, counts))
        finally:
            stop.set()
            sink.join(5)
    print(
        f"vehicles={n} cpu_ms_per_step={r['cpu_ms_per_step']:.3f} "
        f"frames_per_step={r['frames_per_step']:.1f} cpu_us_per_frame={r['cpu_us_per_frame']:.2f}"
    )


if __name__ == "__main__":
    main()
