"""Zenoh's own threads on a bare receiver: where a companion's Zenoh CPU goes (issue 14 §2).

    python -m swarm_tools.bench.zenoh_threads [--seconds 8] [--rounds 2] [--port 29200]
        [--pattern spread burst] [--dial] [--json FILE]

Two plain Zenoh sessions on loopback, nothing of the daemon: a receiver (24 keys into one
``RingChannel``, drained every 50 ms, as :class:`companion.bus.zenoh_bus.SwarmBus` does) and
a sender on one link putting 24 states of 110 bytes every 50 ms (480 a second), either each
at its own phase of the period (``spread``, as a fleet publishes) or in one burst. For each
pattern, ``--rounds`` times, the receiver runs with Zenoh's default runtimes and then with
``zenoh.threads: lean`` (:mod:`companion.bus.zenoh_threads`); its CPU by thread is read from
/proc over ``--seconds``. ``--dial``: the receiver dials the sender (the link's socket is then
on Zenoh's ``net`` runtime instead of ``acc``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from companion.bus.zenoh_threads import LEAN, RUNTIME_ENV

KEYS = 24
PERIOD = 0.05
HERE = "swarm_tools.bench.zenoh_threads"  # run by -m: __name__ is __main__


def _config(endpoint: str, listen: bool) -> Any:
    import zenoh

    c = zenoh.Config()
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/link/tx/lease", "2000")
    c.insert_json5("listen/endpoints" if listen else "connect/endpoints", json.dumps([endpoint]))
    return c


def receive(endpoint: str, listen: bool, count: str) -> None:
    """The receiver: a ring of states drained every period (until killed); how many it has
    received so far is written to the file ``count`` every second."""
    import zenoh

    session = zenoh.open(_config(endpoint, listen))
    ring = session.declare_subscriber("bench/state/*", zenoh.handlers.RingChannel(4096))
    n, written = 0, time.monotonic()
    while True:
        time.sleep(PERIOD)
        while ring.try_recv() is not None:
            n += 1
        if time.monotonic() - written >= 1.0:
            Path(count).write_text(str(n))
            written = time.monotonic()


def send(endpoint: str, listen: bool, spread: bool) -> None:
    """The sender: 24 keys, each at its own phase (``spread``) or all in one burst."""
    import zenoh

    session = zenoh.open(_config(endpoint, listen))
    drop, high = zenoh.CongestionControl.DROP, zenoh.Priority.INTERACTIVE_HIGH
    pubs = [
        session.declare_publisher(
            f"bench/state/{k}", congestion_control=drop, express=True, priority=high
        )
        for k in range(KEYS)
    ]
    payload, start, seq = bytes(110), time.monotonic(), 0
    while True:
        seq += 1
        for k, pub in enumerate(pubs):
            if spread:
                time.sleep(max(0.0, start + PERIOD * (seq + k / KEYS) - time.monotonic()))
            pub.put(payload)
        if not spread:
            time.sleep(max(0.0, start + PERIOD * seq - time.monotonic()))


def thread_seconds(pid: int) -> dict[str, float]:
    """CPU seconds of ``pid``'s threads by name without their number (``main``: the first)."""
    out: dict[str, float] = {}
    tck = os.sysconf("SC_CLK_TCK")
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            head, tail = task.joinpath("stat").read_text().rsplit(")", 1)
        except OSError:
            continue
        fields = tail.split()
        name = head.split("(", 1)[1].rstrip("0123456789").rstrip("-")
        kind = "main" if task.name == str(pid) else name
        out[kind] = out.get(kind, 0.0) + (int(fields[11]) + int(fields[12])) / tck
    return out


def _count(path: Path) -> int:
    try:
        return int(path.read_text() or 0)
    except (OSError, ValueError):
        return 0


def measure(seconds: float, port: int, spread: bool, runtime: str | None, dial: bool) -> dict:
    """One leg: the receiver's CPU by thread, % of one core."""
    endpoint = f"tcp/127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if k != RUNTIME_ENV}
    here = [sys.executable, "-c"]
    rx_env = dict(env, **({RUNTIME_ENV: runtime} if runtime else {}))
    count = Path(tempfile.mkdtemp()) / "received"
    rx = subprocess.Popen(
        [*here, f"from {HERE} import receive; receive({endpoint!r}, {not dial}, {str(count)!r})"],
        env=rx_env,
    )  # fmt: skip
    time.sleep(2.0)
    tx = subprocess.Popen(
        [*here, f"from {HERE} import send; send({endpoint!r}, {dial}, {spread})"], env=env
    )
    try:
        time.sleep(3.0)
        t0, w0, n0 = thread_seconds(rx.pid), time.monotonic(), _count(count)
        time.sleep(seconds)
        t1, w1, n1 = thread_seconds(rx.pid), time.monotonic(), _count(count)
        if rx.poll() is not None or tx.poll() is not None:
            raise RuntimeError("the receiver or the sender ended early (see its output)")
    finally:
        for p in (tx, rx):
            p.kill()
            p.wait()
    by = {k: round(100 * (v - t0.get(k, 0.0)) / (w1 - w0), 2) for k, v in sorted(t1.items())}
    return {
        "pattern": "spread" if spread else "burst",
        "threads": "lean" if runtime else "zenoh",
        "dial": dial,
        "received_per_s": round((n1 - n0) / (w1 - w0), 1),
        "cpu_pct_core": round(sum(by.values()), 2),
        "threads_pct_core": by,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--port", type=int, default=29200)
    ap.add_argument("--pattern", nargs="+", choices=("spread", "burst"), default=["spread"])
    ap.add_argument("--dial", action="store_true", help="the receiver dials the sender")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()
    results = []
    for _ in range(args.rounds):
        for pattern in args.pattern:
            for runtime in (None, LEAN):
                r = measure(args.seconds, args.port, pattern == "spread", runtime, args.dial)
                results.append(r)
                by = ", ".join(f"{k} {v:.2f}" for k, v in r["threads_pct_core"].items() if v)
                print(f"[{r['pattern']} {r['threads']}] receiver CPU {r['cpu_pct_core']:.2f} %"
                      f" of one core ({r['received_per_s']:.0f} samples/s): {by}",
                      flush=True)  # fmt: skip
    for pattern in args.pattern:
        mine = [r for r in results if r["pattern"] == pattern]
        cpu = {
            t: sum(r["cpu_pct_core"] for r in mine if r["threads"] == t) for t in ("zenoh", "lean")
        }
        print(f"{pattern}: lean / zenoh receiver CPU {cpu['lean'] / max(cpu['zenoh'], 1e-9):.2f}")
    if args.json:
        args.json.write_text(json.dumps({"seconds": args.seconds, "runs": results}, indent=1))


if __name__ == "__main__":
    main()
