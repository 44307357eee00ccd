"""CPU per physics step of one simulator process, unpaced (issue 14 §4).

    python -m swarm_tools.bench.sim_step_cpu [--vehicles 244] [--steps 250] [--kernel]

A fleet of the PX4 persona (wire tap off) is started and stepped as fast as it goes: 100
steps of warm-up, then ``--steps`` measured. Without ``--kernel`` every link's socket is
swapped for a counter, so the figure is the simulator's Python alone; with it the frames go
out through the kernel to a sink process on every port. Reported: CPU per step, frames per
step, CPU per frame. It imports nothing but ``sim_bridge``, so an older tree can be measured
with this file: ``PYTHONPATH=/tmp/old python swarm_tools/bench/sim_step_cpu.py`` (A/B in one
run; a shared host moves the figures by tens of per cent, the ratio less). Ports
``--base-port``..+499 on 127.0.0.1 (the simulator) and 127.0.0.2 (the sink).
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing as mp
import selectors
import socket
import time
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=244)
    ap.add_argument("--steps", type=int, default=250)
    ap.add_argument("--kernel", action="store_true", help="send for real, to a sink process")
    ap.add_argument("--base-port", type=int, default=24500)
    args = ap.parse_args()
    n, base = args.vehicles, args.base_port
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
