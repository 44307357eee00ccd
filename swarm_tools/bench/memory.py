"""Memory growth of the simulator and of one companion, traced (issue 12 §4).

    python -m swarm_tools.bench.memory sim [--vehicles 10] [--seconds 180] [--every 30]
                                           [--baseline-src /path/to/other/checkout]
    python -m swarm_tools.bench.memory companion [--seconds 180] [--every 30]

``sim``: a simulator with ``--vehicles`` PX4s, each with a client (a heartbeat at 1 Hz and a
velocity setpoint at 20 Hz, reading everything sent back), like the soak's companions but
without their cost. ``companion``: one companion (of two) flying against a simulator. The
traced process runs under :mod:`swarm_tools.bench.memtrace`; the report is its RSS and
traced memory per sample (RSS includes tracemalloc's own tables, about twice the traced
memory) and the allocation sites that grew most. With
``--baseline-src`` a second simulator from that checkout runs beside it (other ports), A/B.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from swarm_tools.bench import flood

API_LOCAL, API_REMOTE, ZENOH, CONTROL = 54100, 54200, 54300, 54090
BASELINE_OFFSET = 400  # the baseline simulator's ports: these + 400
PY = [sys.executable, "-m"]
MEMTRACE = Path(__file__).with_name("memtrace.py")


def fleet_yaml(n: int, extra: str = "", offset: int = 0) -> str:
    return (
        f"vehicles: {n}\npersona: px4\nready_after: 1\nhomes: {{layout: grid, spacing: 6}}\n"
        f"ports: {{api_local: {API_LOCAL + offset}, api_remote: {API_REMOTE + offset}, "
        f"gcs_local: null}}\ncontrol_port: {CONTROL + offset}\n{extra}"
    )


def traced(out: Path, every: float, module_args: list[str]) -> list[str]:
    """The command running ``module_args`` under memtrace (by path: any checkout's code)."""
    return [sys.executable, str(MEMTRACE), "--out", str(out), "--every", str(every), "--",
            *module_args]  # fmt: skip


@contextlib.contextmanager
def started(
    args: list[str], log: Path, src: str | None = None
) -> Iterator[subprocess.Popen[bytes]]:
    """``args`` running (``src``: with that checkout first on the path), stopped on exit."""
    env = None if src is None else {**os.environ, "PYTHONPATH": src}
    with open(log, "wb") as f:
        proc = subprocess.Popen(args, stdout=f, stderr=f, env=env)
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def clients(n: int, seconds: float, offset: int = 0) -> int:
    """Drive ``n`` vehicles' API links for ``seconds``: frames received."""
    from pymavlink.dialects.v20 import common as mav

    socks, encs = [], []
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", API_REMOTE + offset + i))
        s.setblocking(False)
        socks.append(s)
        encs.append(mav.MAVLink(None, srcSystem=200 + i, srcComponent=191))
    received, tick = 0, 0
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        for i, (s, enc) in enumerate(zip(socks, encs, strict=True)):
            if tick % 20 == 0:
                hb = enc.heartbeat_encode(
                    mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0
                )
                s.sendto(hb.pack(enc), ("127.0.0.1", API_LOCAL + offset + i))
            sp = enc.set_position_target_local_ned_encode(
                int(tick * 50), i + 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b0000_1111_1100_0111,
                0, 0, 0, 0.5, 0.0, 0.0, 0, 0, 0, 0, 0,
            )  # fmt: skip
            s.sendto(sp.pack(enc), ("127.0.0.1", API_LOCAL + offset + i))
            with contextlib.suppress(BlockingIOError):
                while True:
                    s.recv(65536)
                    received += 1
        tick += 1
        time.sleep(0.05)
    for s in socks:
        s.close()
    return received


def run_sim(n: int, seconds: float, every: float, tmp: Path, extra: str,
            baseline: str | None) -> list[tuple[str, Path]]:  # fmt: skip
    """This checkout's simulator (and ``baseline``'s beside it): their trace files."""
    runs = [("this", None, 0)] + (
        [] if baseline is None else [("baseline", baseline, BASELINE_OFFSET)]
    )
    with contextlib.ExitStack() as stack:
        for name, src, off in runs:
            (tmp / f"{name}.yaml").write_text(fleet_yaml(n, extra, off))
            args = ["swarm_tools.cli", "sim", "--config", str(tmp / f"{name}.yaml")]
            stack.enter_context(started(traced(tmp / f"{name}.json", every, args),
                                        tmp / f"{name}.log", src))  # fmt: skip
        time.sleep(3.0)
        threads = [threading.Thread(target=clients, args=(n, seconds, off)) for _, _, off in runs]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    return [(name, tmp / f"{name}.json") for name, _, _ in runs]


def run_companion(seconds: float, every: float, tmp: Path) -> Path:
    """Companion 0 traced, flying a two-vehicle swarm (one vehicle alone never leaves
    form) with companion 1 untraced."""
    (tmp / "fleet.yaml").write_text(fleet_yaml(2))
    cfg = flood.COMPANION.replace("end: [400, 0]", "end: [1200, 0]")
    (tmp / "companion.yaml").write_text(cfg.format(swarm="memory", altitude=8.0))
    out = tmp / "companion_trace.json"
    cmds = []
    for i in range(2):
        cmds.append(["swarm_tools.cli", "companion", "--config", str(tmp / "companion.yaml"),
                     "--vehicle-id", str(i), "--mavlink", f"udpin:127.0.0.1:{API_REMOTE + i}",
                     "--zenoh-listen", f"tcp/127.0.0.1:{ZENOH + i}",
                     "--zenoh-connect", f"tcp/127.0.0.1:{ZENOH + 1 - i}",
                     "--tick-log", str(tmp / f"tick{i}.jsonl")])  # fmt: skip
    sim = [*PY, "swarm_tools.cli", "sim", "--config", str(tmp / "fleet.yaml")]
    with contextlib.ExitStack() as stack:
        stack.enter_context(started(sim, tmp / "sim.log"))
        stack.enter_context(started(traced(out, every, cmds[0]), tmp / "companion0.log"))
        stack.enter_context(started([*PY, *cmds[1]], tmp / "companion1.log"))
        time.sleep(seconds + 2.0)
    states = [flood._state(tmp / f"tick{i}.jsonl") for i in range(2)]
    print(f"companion states at the end: {states}", flush=True)
    return out


def report(trace: Path) -> str:
    samples: list[dict[str, Any]] = json.loads(trace.read_text()) if trace.exists() else []
    if not samples:
        return f"no samples in {trace}"
    lines = ["| t s | RSS MB | traced MB |", "|---|---|---|"]
    lines += [f"| {s['t']:.0f} | {s['rss_mb']:.1f} | {s['traced_mb']:.2f} |" for s in samples]
    lines += ["", "grew most since the first sample (last sample):"]
    lines += [
        f"  {x['grew_kb']:+9.1f} kB  {x['count']:7d}  {x['site']}" for x in samples[-1]["top"]
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=["sim", "companion"])
    p.add_argument("--vehicles", type=int, default=10)
    p.add_argument("--seconds", type=float, default=180.0)
    p.add_argument("--every", type=float, default=30.0)
    p.add_argument("--sim-extra", default="", help="YAML lines added to the fleet file")
    p.add_argument("--baseline-src", help="sim: another checkout's simulator beside this one")
    p.add_argument("--workdir", help="keep the logs and traces here (default: a temp dir)")
    args = p.parse_args(argv)
    with contextlib.ExitStack() as stack:
        tmp = Path(args.workdir or stack.enter_context(tempfile.TemporaryDirectory()))
        tmp.mkdir(parents=True, exist_ok=True)
        if args.what == "sim":
            traces = run_sim(args.vehicles, args.seconds, args.every, tmp, args.sim_extra,
                             args.baseline_src)  # fmt: skip
        else:
            traces = [("companion", run_companion(args.seconds, args.every, tmp))]
        for name, trace in traces:
            print(f"## {name}\n{report(trace)}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
