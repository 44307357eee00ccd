"""Soak: a 10-vehicle flight for ``--minutes`` with a fault every minute.

    python -m swarm_tools.bench.soak --minutes 30 [--vehicles 10] [--out out/bench] [--keep DIR]
    python -m swarm_tools.bench.soak --bed --minutes 30 [--prefix P] [--faults K,...] [--delay S]

``--bed``: the same soak on the multi-host test bed, with partitions
(:mod:`swarm_tools.bench.soak_bed`); the rest of this docstring is the loopback soak.

A simulator and one companion per vehicle (:func:`flood.fleet`) fly a line long enough for
the whole soak (0.5 m/s along 1.2 km: 40 min). Each minute, 20 s in, one fault in turn on
the next vehicle:

* ``kill``: the companion is SIGKILLed and started again 2 s later (as a supervisor would);
* ``freeze``: the companion is SIGSTOPped for 5 s, then SIGCONTed;
* ``loss``: the simulator's links of that vehicle lose 50 % both ways for 10 s (its
  fault injection, sim_bridge/faults.py, through the control port);
* ``telemetry``: that vehicle's telemetry frozen for 5 s (the simulator's fault).

A network partition needs namespaces or a filter (issue 12 §1), so it is not among them.
Three times a minute the RSS and open file descriptors of every process are sampled. Per fault: the
time until every companion is again in a formation state and ticking (recovered). Per
minute: the ring's p95 radius error (|distance from the centroid − radius|, the drift), the
vehicle farthest off it, and the spread of the vehicles' progress values (max − min of the
last ``s`` each logged). The report is a table per minute and, per process, RSS and fds
first → last sample. ``--keep DIR``: the tick logs and process logs stay there.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from sim_bridge.control import TOKEN_NAME, read_token_file
from sim_bridge.control import request as control_request
from swarm_tools.bench import flood
from swarm_tools.bench.fuzz_live import RADIUS, READY, _p95, _window, ring_errors

FAULTS = ("kill", "freeze", "loss", "telemetry")
COMPANION = flood.COMPANION.replace("end: [400, 0]", "end: [1200, 0]")
PORTS = flood.Ports(16000, 16040, 16100, control=16090)


def sample(pid: int) -> tuple[float, int]:
    """(RSS MB, open fds) of a process (NaN, -1 when it is gone)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        rss = next(int(x.split()[1]) for x in status.splitlines() if x.startswith("VmRSS"))
        return rss / 1024.0, len(os.listdir(f"/proc/{pid}/fd"))
    except (OSError, StopIteration):
        return float("nan"), -1


def control(port: int, request: dict[str, Any], tmp: Path) -> bool:
    """One request to the simulator's control port, with the run's token (in ``tmp``)."""
    token = read_token_file(tmp / TOKEN_NAME)
    return bool(control_request(port, token, request).get("ok"))


def recovered(logs: list[Path]) -> bool:
    """Every companion ticked in the last second, in a formation state."""
    now = time.monotonic()
    for p in logs:
        ticks = flood.read_ticks(p)
        if not ticks or ticks[-1]["state"] not in READY or now - ticks[-1]["t"] > 1.0:
            return False
    return True


def worst_and_spread(records: list[list[dict[str, Any]]], t0: float, t1: float,
                     radius: float = RADIUS) -> tuple[int | None, float, float]:  # fmt: skip
    """In [t0, t1]: the vehicle whose mean |distance from the centroid − radius| is largest,
    that mean (m), and the spread of the last progress values (max − min, m)."""
    err: dict[int, list[float]] = {}
    bins: dict[int, dict[int, list[float]]] = {}
    last_s = []
    for v, recs in enumerate(records):
        inside = _window(recs, t0, t1)
        if inside:
            last_s.append(float(inside[-1]["s"]))
        for r in inside:
            if r.get("own"):
                bins.setdefault(round(r["t"] * 10), {})[v] = r["own"][:2]
    for by_vehicle in bins.values():
        if len(by_vehicle) < len(records):
            continue
        cn = sum(p[0] for p in by_vehicle.values()) / len(by_vehicle)
        ce = sum(p[1] for p in by_vehicle.values()) / len(by_vehicle)
        for v, p in by_vehicle.items():
            err.setdefault(v, []).append(abs(((p[0] - cn) ** 2 + (p[1] - ce) ** 2) ** 0.5 - radius))
    means = {v: sum(e) / len(e) for v, e in err.items()}
    worst = max(means, key=means.__getitem__) if means else None
    spread = max(last_s) - min(last_s) if last_s else float("nan")
    return worst, (means[worst] if worst is not None else float("nan")), spread


def inject(kind: str, v: int, procs: list[subprocess.Popen[bytes]], tmp: Path) -> None:
    """Start fault ``kind`` on vehicle ``v`` and end it (blocking for its duration)."""
    proc = procs[v + 1]
    if kind == "kill":
        proc.kill()
        proc.wait(10)
        time.sleep(2.0)
        log = open(tmp / f"c{v}.log", "ab")  # noqa: SIM115 (the child holds it)
        procs[v + 1] = subprocess.Popen(proc.args, stdout=log, stderr=log)
        log.close()
    elif kind == "freeze":
        proc.send_signal(signal.SIGSTOP)
        time.sleep(5.0)
        proc.send_signal(signal.SIGCONT)
    elif kind == "loss":
        assert PORTS.control is not None
        control(PORTS.control, {"vehicle": v, "fault": "link_loss", "on": True, "value": 0.5}, tmp)
        time.sleep(10.0)
        control(PORTS.control, {"vehicle": v, "fault": "link_loss", "on": False}, tmp)
    else:
        assert PORTS.control is not None
        control(PORTS.control, {"vehicle": v, "fault": "telemetry_freeze", "on": True}, tmp)
        time.sleep(5.0)
        control(PORTS.control, {"vehicle": v, "fault": "telemetry_freeze", "on": False}, tmp)


def soak(minutes: float, n: int, tmp: Path, timeout: float = 180.0) -> dict[str, Any]:
    """Fly, fault, sample; the per-minute rows and the per-process resource samples."""
    procs: list[subprocess.Popen[bytes]] = []
    rows: list[dict[str, Any]] = []
    samples: dict[str, list[tuple[float, float, int]]] = {}
    with flood.fleet(n, PORTS, tmp, False, procs=procs, companion=COMPANION) as (logs, _):
        deadline = time.monotonic() + timeout
        while not all(flood._state(p) in READY for p in logs):
            if time.monotonic() > deadline:
                raise RuntimeError(f"fleet not ready: {[flood._state(p) for p in logs]}")
            time.sleep(0.5)
        t_start = time.monotonic()

        def take() -> None:
            for i, p in enumerate(procs):
                name = "simulator" if i == 0 else f"companion {i - 1}"
                rss, fds = sample(p.pid)
                samples.setdefault(name, []).append((time.monotonic() - t_start, rss, fds))

        for minute in range(int(minutes)):
            m0 = t_start + 60.0 * minute
            while time.monotonic() < m0 + 20.0:
                time.sleep(0.5)
            take()
            kind, v = FAULTS[minute % len(FAULTS)], minute % n
            f0 = time.monotonic()
            inject(kind, v, procs, tmp)
            rec = None
            while time.monotonic() < m0 + 60.0:
                if rec is None and recovered(logs):
                    rec = time.monotonic() - f0
                if time.monotonic() > m0 + 30.0 and len(samples["simulator"]) < 3 * minute + 2:
                    take()
                time.sleep(0.25)
            take()
            records = [flood.read_ticks(p) for p in logs]
            crashed = [i - 1 for i, p in enumerate(procs) if i and p.poll() is not None]
            worst, worst_m, spread = worst_and_spread(records, m0 + 45.0, m0 + 60.0)
            rows.append({"minute": minute + 1, "fault": kind, "vehicle": v,
                         "recovered_s": rec, "crashed": crashed,
                         "ring_p95_m": _p95(ring_errors(records, m0 + 45.0, m0 + 60.0)),
                         "worst": worst, "worst_m": worst_m, "s_spread_m": spread,
                         "states": sorted({flood._state(p) for p in logs})})  # fmt: skip
            print(json.dumps(rows[-1]), flush=True)
    return {"vehicles": n, "minutes": minutes, "rows": rows, "samples": samples}


def table(r: dict[str, Any]) -> str:
    lines = ["| minute | fault | vehicle | recovered after s | ring p95 m (last 15 s) "
             "| farthest off (mean m) | progress spread m | states |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for row in r["rows"]:
        rec = "never" if row["recovered_s"] is None else f"{row['recovered_s']:.1f}"
        lines.append(f"| {row['minute']} | {row['fault']} | {row['vehicle']} | {rec} "
                     f"| {row['ring_p95_m']:.2f} | {row['worst']} ({row['worst_m']:.2f}) "
                     f"| {row['s_spread_m']:.2f} | {', '.join(row['states'])} |")  # fmt: skip
    lines += ["", "| process | RSS MB first → last | fds first → last |", "|---|---|---|"]
    for name, xs in r["samples"].items():
        lines.append(f"| {name} | {xs[0][1]:.0f} → {xs[-1][1]:.0f} | {xs[0][2]} → {xs[-1][2]} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--vehicles", type=int, default=10, choices=range(2, 11))
    p.add_argument("--out", help="folder for soak.json")
    p.add_argument("--keep", help="folder for the tick logs and process logs (default: a temp dir)")
    p.add_argument("--bed", action="store_true", help="on the multi-host test bed (root)")
    p.add_argument("--prefix", default="swnbs", help="--bed: namespace name prefix")
    p.add_argument("--faults", default="kill,freeze,loss,partition", help="--bed: kinds in turn")
    p.add_argument("--config", default="config/fleet_demo.yaml", help="--bed: the fleet file")
    p.add_argument(
        "--delay", type=float, default=0.0, help="--bed: s one way on Zenoh links (relay hub)"
    )
    args = p.parse_args(argv)
    if args.bed:
        from swarm_tools.bench import soak_bed

        return soak_bed.main(args.minutes, args.vehicles, args.out, args.config, args.prefix,
                             args.faults, args.delay)  # fmt: skip
    with contextlib.ExitStack() as stack:
        tmp = args.keep or stack.enter_context(tempfile.TemporaryDirectory())
        r = soak(args.minutes, args.vehicles, Path(tmp))
    print(table(r))
    ok = all(row["recovered_s"] is not None for row in r["rows"])
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("PASS: every fault recovered" if ok else "FAIL: a fault was not recovered")
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "soak.json").write_text(json.dumps(r, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
