"""The delaying relays side by side (root): ten old relays (one asyncio process per host,
``swarm_tools.netbed.relay``) and the hub (one process for every link,
``swarm_tools.netbed.hub``) carrying the same traffic at the same time, with and without loss.

``python -m swarm_tools.bench.relay_cpu [--vehicles 10] [--seconds 60] [--losses 0,0.3]
[--delay 0.2] [--tick 0.005] [--rate 20] [--size 200] [--probes 1] [--prefix swr] [--out DIR]``

On a bed of ``--vehicles`` hosts, every host has a client to every other host through each
relay set (a full mesh, as Zenoh's peers make), sending a ``--size`` byte record ``--rate``
times a second that the far host echoes (:mod:`swarm_tools.netbed.traffic`). For each loss
(on every vehicle host's egress, as scenario (a)): the one-way delay across each relay
(:func:`swarm_tools.netbed.probe.probe`, TCP, with the mesh idle), then the CPU time each
set used (``/proc/PID/stat``) over ``--seconds`` of the mesh traffic and its round trips.
Ports 24000-24499 (of this bench's range). Writes ``DIR/relay_cpu.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from swarm_tools.netbed import impair
from swarm_tools.netbed.bed import Bed
from swarm_tools.netbed.ip import in_netns
from swarm_tools.netbed.plan import Plan, make_plan
from swarm_tools.netbed.probe import ProbeResult, probe
from swarm_tools.netbed.traffic import Traffic

OLD, OLD_SINK, NEW, NEW_SINK = 24000, 24100, 24200, 24300  # + vehicle
PROBE_OLD, PROBE_NEW, PROBE_SINK = 24400, 24401, 24402  # on vehicle 1's host
PY = [sys.executable, "-P", "-m"]
_TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """User + system CPU s of process ``pid`` so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS


def _start(cmd: list[str]) -> subprocess.Popen[str]:
    # stderr: the old relay prints a CancelledError per open connection when terminated
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert p.stdout is not None
    p.stdout.readline()  # listening
    return p


def relays(plan: Plan, n: int, delay: float, tick: float) -> dict[str, list[Any]]:
    """The old relays (one per host, and one for the probe) and the hub (all links)."""
    old = []
    for i in range(n):
        h = plan.vehicle(i)
        args = ["--listen", f"{h.address}:{OLD + i}", "--to", f"127.0.0.1:{OLD_SINK + i}"]
        old.append(_start(in_netns(h.netns, [*PY, "swarm_tools.netbed.relay", *args,
                                              "--delay", f"{delay}"])))  # fmt: skip
    v1 = plan.vehicle(1)
    probe_old = _start(in_netns(v1.netns, [*PY, "swarm_tools.netbed.relay", "--delay", f"{delay}",
                                           "--listen", f"{v1.address}:{PROBE_OLD}",
                                           "--to", f"127.0.0.1:{PROBE_SINK}"]))  # fmt: skip
    links = []
    for i in range(n):
        h = plan.vehicle(i)
        links += ["--link", h.netns, f"{h.address}:{NEW + i}", f"127.0.0.1:{NEW_SINK + i}"]
    links += ["--link", v1.netns, f"{v1.address}:{PROBE_NEW}", f"127.0.0.1:{PROBE_SINK}"]
    hub = _start([*PY, "swarm_tools.netbed.hub", "--delay", f"{delay}", "--tick", f"{tick}",
                  *links])  # fmt: skip
    return {"old": old, "probe_old": [probe_old], "new": [hub]}


def traffic(plan: Plan, n: int, size: int, rate: float) -> Traffic:
    t = Traffic(size, rate)
    for i in range(n):
        h = plan.vehicle(i)
        t.serve(h.netns, ("127.0.0.1", OLD_SINK + i))
        t.serve(h.netns, ("127.0.0.1", NEW_SINK + i))
    for i in range(n):
        for j in range(n):
            if i != j:
                far = plan.vehicle(i).address
                t.connect("old", plan.vehicle(j).netns, (far, OLD + i))
                t.connect("new", plan.vehicle(j).netns, (far, NEW + i))
    return t


def _probe_row(r: ProbeResult) -> dict[str, Any]:
    return {"sent": r.sent, "received": r.received,
            **{f"p{q}_ms": round(r.delay_ms(q), 2) for q in (50, 95, 99, 100)}}  # fmt: skip


def one_loss(
    plan: Plan, procs: dict[str, list[Any]], t: Traffic, seconds: float, probes: int = 1
) -> dict[str, Any]:
    """``probes`` probes of 500 records across each relay (pooled), then the CPU of each set
    over ``seconds`` of traffic."""
    v0, v1 = plan.vehicle(0), plan.vehicle(1)
    row: dict[str, Any] = {}
    pooled: dict[str, ProbeResult] = {}
    for _ in range(probes):  # alternating, each a fresh connection (a new loss pattern)
        for name, port in (("old", PROBE_OLD), ("new", PROBE_NEW)):
            r = probe(v0.netns, v1.netns, v1.address, port, 500, 0.005, tcp_to=PROBE_SINK)
            print(f"  probe {name}: {r.line()}", file=sys.stderr, flush=True)
            was = pooled.get(name, ProbeResult(0, 0, []))
            pooled[name] = ProbeResult(was.sent + r.sent, was.received + r.received,
                                       was.delays_ms + r.delays_ms)  # fmt: skip
    for name, r in pooled.items():
        row[f"probe_{name}"] = _probe_row(r)
    t.run(3.0, keep=False)  # warm: every connection accepted and flowing
    for rtts in t.rtts.values():
        rtts.clear()
    before = {k: [cpu_s(p.pid) for p in ps] for k, ps in procs.items()}
    wall = seconds
    t.run(seconds)
    for k, ps in procs.items():
        used = sum(cpu_s(p.pid) for p in ps) - sum(before[k])
        row[f"cpu_{k}"] = round(used / wall, 4)  # cores
    for group, rtts in t.rtts.items():
        ms = np.array(rtts) * 1000.0
        row[f"rtt_{group}"] = {"records": len(ms), "p50_ms": round(float(np.median(ms)), 1),
                               "p99_ms": round(float(np.percentile(ms, 99)), 1)}  # fmt: skip
    row["cpu_ratio_old_new"] = round(row["cpu_old"] / max(row["cpu_new"], 1e-9), 2)
    return row


def table(rows: dict[str, dict[str, Any]]) -> str:
    lines = ["| loss | relays | CPU (cores) | RTT p50 / p99 ms (records) | probe one-way p50 / p95"
             " / p99 / max ms |", "|---|---|---|---|---|"]  # fmt: skip
    for loss, r in rows.items():
        for k, label in (("old", "old: one per host"), ("new", "hub: one process")):
            rt, pr = r[f"rtt_{k}"], r[f"probe_{k}"]
            lines.append(f"| {loss} | {label} | {r[f'cpu_{k}']:.3f} | {rt['p50_ms']} / "
                         f"{rt['p99_ms']} ({rt['records']}) | {pr['p50_ms']} / {pr['p95_ms']}"
                         f" / {pr['p99_ms']} / {pr['p100_ms']} |")  # fmt: skip
        lines.append(f"| {loss} | ratio old / hub | {r['cpu_ratio_old_new']} | | |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarm_tools.bench.relay_cpu")
    p.add_argument("--vehicles", type=int, default=10)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--losses", default="0,0.3")
    p.add_argument("--delay", type=float, default=0.2)
    p.add_argument("--tick", type=float, default=0.005)
    p.add_argument("--rate", type=float, default=20.0)
    p.add_argument("--size", type=int, default=200)
    p.add_argument("--probes", type=int, default=1, help="probes of 500 records per relay")
    p.add_argument("--prefix", default="swr")
    p.add_argument("--out", default="out/bench/relay_cpu")
    a = p.parse_args(argv)
    n = a.vehicles
    plan = make_plan(n, prefix=a.prefix)
    rows: dict[str, dict[str, Any]] = {}
    with Bed(plan):
        procs = relays(plan, n, a.delay, a.tick)
        t = None
        try:
            for h in plan.hosts:
                impair.prepare(h.netns)
            t = traffic(plan, n, a.size, a.rate)
            for loss in (float(x) for x in a.losses.split(",")):
                for k in range(n):
                    impair.set_loss(plan.vehicle(k).netns, loss, k)
                print(f"loss {loss}:", file=sys.stderr, flush=True)
                rows[f"{loss:g}"] = one_loss(plan, procs, t, a.seconds, a.probes)
                print(json.dumps(rows[f"{loss:g}"]), file=sys.stderr, flush=True)
        finally:
            if t is not None:
                t.close()
            for ps in procs.values():
                for proc in ps:
                    proc.terminate()
                    proc.wait(10)
    out = FsPath(a.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"vehicles": n, "seconds": a.seconds, "delay": a.delay, "tick": a.tick,
            "rate": a.rate, "size": a.size, "probes": a.probes}  # fmt: skip
    (out / "relay_cpu.json").write_text(json.dumps({"setup": meta, "rows": rows}, indent=2))
    (out / "relay_cpu.md").write_text(table(rows))
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
