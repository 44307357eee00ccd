"""What one Zenoh delivery costs on this host, in a peer mesh and through one router (issue
14 §3: can Zenoh alone deliver N² states a second on 2 cores?).

    python -m swarm_tools.bench.zenoh_fanout [--sizes 10 20 40] [--topology peer router]
        [--workers 4 [P ...]] [--seconds 15] [--rounds 1] [--port-base 30000]
        [--security plain [tls]] [--json FILE]

N simulated vehicles, each its own Zenoh session made by the daemon's config builder
(:func:`companion.bus.zenoh_bus.zenoh_config`; ``zenoh.threads: lean``, the daemon's
default), spread over ``--workers`` processes (:mod:`swarm_tools.bench.zenoh_fanout_node`;
several: each size with each, in turn, an A/B in one run; N or more: one a vehicle, as
daemons are):
each publishes 60 bytes on its state key every 0.1 s at its own phase and drains every state
from a ``RingChannel`` every 0.05 s. ``peer``: the full mesh the fleet builds (each listens
and dials every vehicle before it); ``router``: each a client of one ``swarm router
--insecure`` (``--security tls``: mutual TLS and access control, keys made by
:func:`swarm_tools.keys.ensure_keys`, the router given the swarm's rules). Once every
vehicle has heard every other, the deliveries drained and the CPU of every thread are read
over ``--seconds``: µs of CPU per delivery of Zenoh's runtime threads in the workers (rx,
tx, net, acc, app), of the router, and of the workers' main threads (Python, with Zenoh's
own put path under ``put``); and, as a projection, the cores N = 100 would take at 10
states a second (every vehicle hearing every other).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import select
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO, Any

from companion.bus.zenoh_threads import RUNTIME_ENV, runtime_spec
from swarm_tools.bench.zenoh_threads import thread_seconds

SWARM = "fanout"
PERIOD = 0.1  # s between two states of a vehicle (publish_every: auto at 20 Hz)
PROJECT_N = 100
NODE = "swarm_tools.bench.zenoh_fanout_node"


def blocks(n: int, workers: int) -> list[list[int]]:
    """Vehicles ``0..n-1`` in at most ``workers`` contiguous blocks, as even as can be."""
    workers = max(1, min(workers, n))
    size, extra = divmod(n, workers)
    out, first = [], 0
    for w in range(workers):
        last = first + size + (1 if w < extra else 0)
        out.append(list(range(first, last)))
        first = last
    return out


def expected_per_s(n: int, period: float = PERIOD) -> float:
    """Deliveries a second when each of ``n`` vehicles hears every other's state."""
    return n * (n - 1) / period


def per_delivery_us(cpu_s: float, deliveries: int) -> float:
    """µs of CPU per delivery (NaN without any delivery)."""
    return 1e6 * cpu_s / deliveries if deliveries else float("nan")


def project_cores(us_per_delivery: float, n: int = PROJECT_N, period: float = PERIOD) -> float:
    """Cores that ``n`` vehicles hearing each other would take at ``us_per_delivery``."""
    return us_per_delivery * expected_per_s(n, period) / 1e6


def split_threads(before: dict[str, float], after: dict[str, float]) -> dict[str, float]:
    """CPU seconds per thread kind between two readings of :func:`thread_seconds`."""
    return {k: v - before.get(k, 0.0) for k, v in sorted(after.items())}


def host_busy() -> tuple[float, float]:
    """The host's busy and total CPU seconds so far, all cores (/proc/stat)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    total = sum(fields[:8]) / os.sysconf("SC_CLK_TCK")
    return total - idle / os.sysconf("SC_CLK_TCK"), total


def _wait_port(port: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise RuntimeError(f"nothing listens on port {port}")


class _Worker:
    def __init__(self, spec: dict[str, Any], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", NODE, json.dumps(spec)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True,
        )  # fmt: skip

    def line(self, timeout: float = 90.0) -> str:
        """The worker's next line (RuntimeError if it ends, or says nothing in ``timeout``)."""
        out: IO[str] | None = self.proc.stdout
        if out is None or not select.select([out], [], [], timeout)[0]:
            raise RuntimeError(f"worker {self.proc.pid}: nothing said in {timeout:g} s")
        text = out.readline()
        if not text:
            raise RuntimeError(f"worker {self.proc.pid} ended (exit {self.proc.poll()})")
        return text.strip()

    def ask(self, word: str) -> None:
        if self.proc.stdin:
            self.proc.stdin.write(word + "\n")
            self.proc.stdin.flush()

    def stop(self) -> None:
        try:
            self.ask("quit")
            self.proc.wait(15)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait()


def _snap(workers: list[_Worker]) -> list[dict[str, Any]]:
    for w in workers:
        w.ask("snap")
    return [json.loads(w.line()) for w in workers]


def _security(mode: str, n: int, keys: Path | None) -> dict[str, Any]:
    if mode == "plain":
        return {"mode": "plain"}
    from swarm_tools.keys import ensure_keys

    assert keys is not None
    ensure_keys(keys, SWARM, range(n), routers=[0])
    return {"mode": "tls", "keys": str(keys), "roster": list(range(n)), "routers": [0]}


def measure(
    n: int, topology: str, workers: int, seconds: float, port_base: int, security: str = "plain",
    keys: Path | None = None, settle: float = 2.0, hear_timeout: float = 60.0,
) -> dict[str, Any]:  # fmt: skip
    """One leg: ``n`` vehicles over ``workers`` processes; figures over ``seconds``."""
    env = {k: v for k, v in os.environ.items() if k != RUNTIME_ENV}
    spec_threads = runtime_spec("lean")
    if spec_threads:
        env[RUNTIME_ENV] = spec_threads
    sec = _security(security, n, keys)
    router: subprocess.Popen[bytes] | None = None
    procs: list[_Worker] = []
    started = time.monotonic()
    try:
        if topology == "router":
            scheme = "tls/localhost" if security == "tls" else "tcp/127.0.0.1"
            how = ["--keys", str(keys), "--vehicles", str(n)] if security == "tls" else []
            router = subprocess.Popen(
                [sys.executable, "-m", "swarm_tools.cli", "router", "--listen",
                 f"{scheme}:{port_base}", "--swarm", SWARM,
                 *(how or ["--insecure"])],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
            )  # fmt: skip
            _wait_port(port_base, 30.0)
        for block in blocks(n, workers):  # in order: a vehicle's peers before it listen
            spec = {"swarm": SWARM, "n": n, "vehicles": block, "topology": topology,
                    "port_base": port_base, "period": PERIOD, "drain": PERIOD / 2,
                    "security": sec}  # fmt: skip
            procs.append(_Worker(spec, env))
            if (said := procs[-1].line()) != "ready":
                raise RuntimeError(f"worker said {said!r}")
        opened = time.monotonic() - started
        deadline = time.monotonic() + hear_timeout
        while True:
            heard = min(s["heard_min"] for s in _snap(procs))
            if heard >= n - 1 or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        all_heard = time.monotonic() - started
        time.sleep(settle)
        r0 = thread_seconds(router.pid) if router else {}
        h0, s0 = host_busy(), _snap(procs)
        time.sleep(seconds)
        s1, h1 = _snap(procs), host_busy()
        r1 = thread_seconds(router.pid) if router else {}
        if router and router.poll() is not None:
            raise RuntimeError("the router ended early")
    finally:
        for w in procs:
            w.stop()
        if router is not None:
            router.terminate()
            try:
                router.wait(15)
            except subprocess.TimeoutExpired:
                router.kill()
                router.wait()
    r = summarise(n, topology, workers, security, s0, s1, r0, r1, heard, opened, all_heard)
    r["host_busy_cores"] = round((h1[0] - h0[0]) / (s1[0]["t"] - s0[0]["t"]), 2)
    return r


def summarise(
    n: int, topology: str, workers: int, security: str, s0: list[dict[str, Any]],
    s1: list[dict[str, Any]], r0: dict[str, float], r1: dict[str, float], heard: int,
    opened: float, all_heard: float,
) -> dict[str, Any]:  # fmt: skip
    """A leg's figures from the workers' snapshots before and after, and the router's."""
    wall = sum(b["t"] - a["t"] for a, b in zip(s0, s1, strict=True)) / len(s0)
    got = sum(b["received"] - a["received"] for a, b in zip(s0, s1, strict=True))
    sent = sum(b["published"] - a["published"] for a, b in zip(s0, s1, strict=True))
    late = sum(b["late"] - a["late"] for a, b in zip(s0, s1, strict=True))
    threads: dict[str, float] = {}
    put_s = drain_s = put_wall = 0.0
    for a, b in zip(s0, s1, strict=True):
        for k, v in split_threads(a["threads"], b["threads"]).items():
            threads[k] = threads.get(k, 0.0) + v
        put_s += b["put_s"] - a["put_s"]
        drain_s += b["drain_s"] - a["drain_s"]
        put_wall += b.get("put_wall_s", 0.0) - a.get("put_wall_s", 0.0)
    links = [k for b in s1 for k in b.get("links", [])]
    main_s = threads.pop("main", 0.0)
    zenoh_s = sum(threads.values())
    router_threads = split_threads(r0, r1)
    router_s = sum(router_threads.values())
    us = {
        "zenoh_threads": per_delivery_us(zenoh_s, got),
        "router": per_delivery_us(router_s, got),
        "python_main": per_delivery_us(main_s, got),
        "main_put": per_delivery_us(put_s, got),
        "main_drain": per_delivery_us(drain_s, got),
    }
    transport = us["zenoh_threads"] + (us["router"] if topology == "router" else 0.0)
    return {
        "n": n, "topology": topology, "workers": len(s0), "security": security,
        "seconds": round(wall, 2), "heard_min": heard,
        "opened_s": round(opened, 1), "all_heard_s": round(all_heard, 1),
        "deliveries_per_s": round(got / wall, 1),
        "expected_per_s": expected_per_s(n),
        "received_ratio": round(got / wall / expected_per_s(n), 4),
        "published_per_s": round(sent / wall, 1), "late_events": late,
        "put_wall_us": round(1e6 * put_wall / sent, 1) if sent else None,
        "links_min": min(links, default=0), "links_sum": sum(links),
        "cores": {
            "zenoh_threads": round(zenoh_s / wall, 3), "router": round(router_s / wall, 3),
            "python_main": round(main_s / wall, 3),
        },
        "zenoh_threads_cores": {k: round(v / wall, 3) for k, v in threads.items() if v},
        "router_threads_cores": {k: round(v / wall, 3) for k, v in router_threads.items() if v},
        "us_per_delivery": {k: round(v, 2) for k, v in us.items()},
        "projection_n100_cores": {
            "transport": round(project_cores(transport), 2),
            "main_put": round(project_cores(us["main_put"]), 2),
            "python_main": round(project_cores(us["python_main"]), 2),
        },
    }  # fmt: skip


def table(results: list[dict[str, Any]]) -> str:
    """The legs as a Markdown table."""
    head = ("| leg | N | delivered/s (÷ expected) | Zenoh threads: cores, µs/delivery | "
            "router: cores, µs | workers' main: cores, µs (put, drain) | N = 100 projected: "
            "transport cores |\n|---|---|---|---|---|---|---|")  # fmt: skip
    rows = [head]
    for r in results:
        c, u = r["cores"], r["us_per_delivery"]
        router = f"{c['router']:.2f}, {u['router']:.1f}" if r["topology"] == "router" else "—"
        leg = f"{r['topology']} {r['security']} ×{r['workers']}"
        got = f"{r['deliveries_per_s']:.0f} ({r['received_ratio']:.3f})"
        zen = f"{c['zenoh_threads']:.2f}, {u['zenoh_threads']:.1f}"
        main = f"{c['python_main']:.2f}, {u['python_main']:.1f}"
        split = f"({u['main_put']:.1f}, {u['main_drain']:.1f})"
        cores = r["projection_n100_cores"]["transport"]
        n = r["n"]
        rows.append(f"| {leg} | {n} | {got} | {zen} | {router} | {main} {split} | {cores:.1f} |")
    return "\n".join(rows)


def projection(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per topology, worker count and security, N = 100 at the µs per delivery of the largest N that
    delivered ≥ 95 % (the cost per delivery fell with N in every run: a flat projection, not
    a fit), with the most deliveries a second any of its legs reached."""
    out: dict[str, Any] = {}
    for leg in sorted({(r["topology"], r["workers"], r["security"]) for r in results}):
        mine = [r for r in results if (r["topology"], r["workers"], r["security"]) == leg]
        held = [r for r in mine if r["received_ratio"] >= 0.95]
        if not held:
            continue
        top = max(held, key=lambda r: r["n"])
        u = top["us_per_delivery"]
        transport = u["zenoh_threads"] + u["router"]
        out[f"{leg[0]}, {leg[1]} workers, {leg[2]}"] = {
            "from_n": top["n"], "transport_us": round(transport, 2),
            "transport_cores": round(project_cores(transport), 2),
            "main_cores": round(project_cores(u["python_main"]), 2),
            "most_delivered_per_s": max(r["deliveries_per_s"] for r in mine),
        }  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--topology", nargs="+", choices=("peer", "router"), default=["peer", "router"])
    ap.add_argument("--workers", type=int, nargs="+", default=[4])
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--port-base", type=int, default=30000)
    ap.add_argument("--security", nargs="+", choices=("plain", "tls"), default=["plain"])
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()
    keys = Path(tempfile.mkdtemp(prefix="fanout-keys-")) if "tls" in args.security else None
    results: list[dict[str, Any]] = []
    failed: list[dict[str, Any]] = []
    leg = 0
    for _ in range(args.rounds):
        for topology in args.topology:
            for n in args.sizes:
                for workers, security in itertools.product(args.workers, args.security):
                    port = args.port_base + 100 * (leg % 19)  # a fresh range a leg
                    leg += 1
                    try:
                        r = measure(n, topology, workers, args.seconds, port, security, keys)
                    except RuntimeError as err:  # recorded; the next leg is run
                        failed.append({"n": n, "topology": topology, "workers": workers,
                                       "security": security, "error": str(err)})  # fmt: skip
                        print(f"| {topology} {security} ×{workers} | {n} | failed: {err} |")
                        continue
                    results.append(r)
                    print(table([r]).splitlines()[-1], flush=True)
    print(table(results))
    fitted = projection(results)
    for topo, f in fitted.items():
        print(f"{topo}: projected, N = 100 at N = {f['from_n']}'s {f['transport_us']:.1f} µs a "
              f"delivery: transport {f['transport_cores']:.1f} cores, workers' main "
              f"{f['main_cores']:.1f} (most delivered: {f['most_delivered_per_s']:.0f}/s)",
              flush=True)  # fmt: skip
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = {"argv": sys.argv[1:], "runs": results, "failed": failed, "projection": fitted}
        args.json.write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
