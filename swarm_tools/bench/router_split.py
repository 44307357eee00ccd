"""The split when one router's host is lost, on a four-host bed (issue 12 (c), needs root).

Two meshed ``swarm router`` processes on hosts ``router0``/``router1``; a subscriber, client
of router 0, hears ``t/x`` and says ``t/y``; a publisher, client of router 1 first then
router 0, says ``t/x`` at 20 Hz and hears ``t/y``. Router 1's host loses its link
(``ip link set eth0 down``); the split is the subscriber's longest gap, ``moved_split_s``
the publisher's (the client that moved). Each ``--guard-ms`` value is flown ``--runs``
times, alternating (A/B in one batch). Hold the bench and integration locks.

    python -m swarm_tools.bench.router_split --runs 3 --guard-ms 0,200
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

LEASE_MS = 2000
DIAL_MS = 2000
PY = sys.executable


def longest_gap(times: list[float], t0: float) -> float | None:
    """The longest gap between samples heard from the last one before ``t0`` on; None if
    nothing was heard before or after ``t0``."""
    before = [t for t in times if t < t0]
    after = sorted(t for t in times if t >= t0)
    if not before or not after:
        return None
    seq = [max(before), *after]
    return max(b - a for a, b in itertools.pairwise(seq))


def client(role: str, out: str, endpoints: list[str]) -> None:
    """One bed client (``pub`` or ``sub``): says one key at 20 Hz, logs when it hears the other."""
    import zenoh

    from companion.bus.security import ZenohSecurity
    from companion.bus.zenoh_bus import zenoh_config
    from companion.config import ZenohConfig

    cfg = ZenohConfig(mode="client", connect=endpoints, lease_ms=LEASE_MS,
                      open_timeout_ms=DIAL_MS, security=ZenohSecurity(mode="plain"))  # fmt: skip
    session = zenoh.open(zenoh_config(cfg, f"bench-{role}", "alpha"))
    say, hear = ("t/x", "t/y") if role == "pub" else ("t/y", "t/x")
    with open(out, "w", buffering=1) as f:
        sub = session.declare_subscriber(hear, lambda _s: f.write(f"{time.monotonic():.3f}\n"))
        pub = session.declare_publisher(say)
        n = 0
        while sub:
            pub.put(str(n))
            n += 1
            time.sleep(0.05)


def fly_once(out: Path, guard_ms: int, prefix: str, port: int, wait_s: float) -> dict[str, object]:
    """One bed: start, lose router 1's host, measure, remove."""
    from swarm_tools.netbed.bed import Bed
    from swarm_tools.netbed.impair import host_down
    from swarm_tools.netbed.plan import make_plan

    plan = make_plan(2, 2, prefix)
    hosts = [plan.host(f"router{k}") for k in (0, 1)]
    ep = [f"tcp/{h.address}:{port}" for h in hosts]
    env = {**os.environ, "RUST_LOG": "warn"}
    procs: list[subprocess.Popen[bytes]] = []

    def start(netns: str, args: list[str], log: Path) -> None:
        cmd = ["ip", "netns", "exec", netns, PY, *args]
        with log.open("wb") as f:
            procs.append(subprocess.Popen(cmd, env=env, stdout=f, stderr=subprocess.STDOUT,
                                          start_new_session=True))  # fmt: skip

    me = ["-m", "swarm_tools.bench.router_split", "client"]
    with Bed(plan):
        try:
            for k in (0, 1):
                args = ["-m", "swarm_tools.cli", "router", "--listen", ep[k], "--connect",
                        ep[1 - k], "--insecure", "--lease-ms", str(LEASE_MS), "--router-id",
                        str(k), "--routers", "2", "--open-timeout-ms", str(DIAL_MS),
                        "--linger-guard-ms", str(guard_ms)]  # fmt: skip
                start(hosts[k].netns, args, out / f"router{k}.log")
            time.sleep(3.0)
            start(plan.vehicle(0).netns, [*me, "sub", str(out / "sub.txt"), ep[0]],
                  out / "sub.log")  # fmt: skip
            start(plan.vehicle(1).netns, [*me, "pub", str(out / "pub.txt"), ep[1], ep[0]],
                  out / "pub.log")  # fmt: skip
            time.sleep(6.0)
            t0 = time.monotonic()
            host_down(hosts[1].netns)
            time.sleep(wait_s)
        finally:
            for p in procs:
                with_pg(p, signal.SIGTERM)
            for p in procs:
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    with_pg(p, signal.SIGKILL)
    heard = {n: [float(x) for x in (out / f"{n}.txt").read_text().split()] for n in ("sub", "pub")}
    split, moved = longest_gap(heard["sub"], t0), longest_gap(heard["pub"], t0)
    return {"guard_ms": guard_ms, "split_s": None if split is None else round(split, 2),
            "moved_split_s": None if moved is None else round(moved, 2)}  # fmt: skip


def with_pg(p: subprocess.Popen[bytes], sig: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(p.pid, sig)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["client"]:
        client(argv[1], argv[2], argv[3:])
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--guard-ms", default="0,200", help="router linger guard values, A/B")
    p.add_argument("--prefix", default="swt", help="namespace prefix")
    p.add_argument("--port", type=int, default=25500, help="the routers' port")
    p.add_argument("--wait", type=float, default=16.0, help="s measured after the loss")
    p.add_argument("--out", default="out/bench/router_split")
    a = p.parse_args(argv)
    rows = []
    for i in range(a.runs):
        for g in (int(v) for v in a.guard_ms.split(",")):
            out = Path(a.out) / f"g{g}_r{i}"
            out.mkdir(parents=True, exist_ok=True)
            row = fly_once(out, g, a.prefix, a.port, a.wait)
            print(json.dumps(row), flush=True)
            rows.append(row)
    (Path(a.out) / "results.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
