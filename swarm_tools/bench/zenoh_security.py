"""What Zenoh security costs: round trip and CPU of a small pub/sub ping-pong on loopback.

Two processes (ping = ``vehicle0``, pong = ``vehicle1``), 100-byte payloads on the swarm's
own state keys, three settings compared round-robin so drift hits each equally:

* ``plain``: tcp, no access control (today's bus);
* ``tls``: mutual TLS with the swarm CA, no access control;
* ``tls+acl``: mutual TLS and the swarm's access-control rules (what ships).

Each round sends ``--burst`` pings back-to-back, then ``--paced`` pings at 50 Hz (the
daemon's rate). Reported: p50/p99 round trip per setting and pattern, CPU seconds of both
processes per round trip, and the ratio to plain. About 40 s with the defaults.

    python -m swarm_tools.bench.zenoh_security [--rounds 2] [--out out/bench]
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from companion.bus.security import ZenohSecurity, apply, security_entries
from swarm_tools.keys import ensure_keys

SWARM = "bench"
P = f"swarm/{SWARM}"
SETTINGS = ("plain", "tls", "tls+acl")
PAYLOAD = bytes(100)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


def _config(setting: str, keys: str, cn: str, listen: str | None, connect: str | None) -> Any:
    c = zenoh.Config()
    proto = "tcp" if setting == "plain" else "tls"
    host = "127.0.0.1" if setting == "plain" else "localhost"
    c.insert_json5("listen/endpoints", json.dumps([f"{proto}/{host}:{listen}"] if listen else []))
    c.insert_json5(
        "connect/endpoints", json.dumps([f"{proto}/{host}:{connect}"] if connect else [])
    )
    c.insert_json5("scouting/multicast/enabled", "false")
    if setting != "plain":
        sec = ZenohSecurity(mode="tls", keys=keys, roster=[0, 1])
        entries = security_entries(sec, cn, SWARM)
        if setting == "tls":
            del entries["access_control"]
        apply(c, entries)
    return c


def pong(setting: str, keys: str, port: int) -> None:
    """Echo ``state/0`` on ``state/1`` until stdin closes; print own CPU seconds."""
    session = zenoh.open(_config(setting, keys, "vehicle1", str(port), None))
    pub = session.declare_publisher(f"{P}/state/1", express=True)
    sub = session.declare_subscriber(f"{P}/state/0", lambda s: pub.put(s.payload))
    cpu0 = time.process_time()
    print("ready", flush=True)
    try:
        sys.stdin.read()
    finally:
        sub.undeclare()
        pub.undeclare()
        session.close()
    print(json.dumps({"cpu": time.process_time() - cpu0}), flush=True)


def _round(setting: str, keys: str, burst: int, paced: int) -> dict[str, Any]:
    port = _free_port()
    child = subprocess.Popen(
        [sys.executable, "-m", "swarm_tools.bench.zenoh_security", "--pong", setting,
         "--keys", keys, "--port", str(port)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert child.stdin is not None and child.stdout is not None
    session = None
    try:
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError(f"pong ({setting}) did not start")
        session = zenoh.open(_config(setting, keys, "vehicle0", None, str(port)))
        got = threading.Event()
        sub = session.declare_subscriber(f"{P}/state/1", lambda _s: got.set())
        pub = session.declare_publisher(f"{P}/state/0", express=True)
        deadline = time.monotonic() + 10
        while not got.is_set():  # until the pong's subscription has reached us
            if time.monotonic() > deadline:
                raise RuntimeError(f"no echo ({setting})")
            pub.put(PAYLOAD)
            got.wait(0.05)
        time.sleep(0.2)
        out: dict[str, Any] = {}
        cpu0, n = time.process_time(), 0
        for name, count, period in (("burst", burst, 0.0), ("paced", paced, 0.02)):
            rtt: list[float] = []
            next_t = time.monotonic()
            for _ in range(count):
                got.clear()
                t0 = time.perf_counter()
                pub.put(PAYLOAD)
                if got.wait(1.0):
                    rtt.append(time.perf_counter() - t0)
                n += 1
                if period:
                    next_t += period
                    time.sleep(max(0.0, next_t - time.monotonic()))
            out[name] = rtt
        out["ping_cpu"], out["n"], out["lost"] = (
            time.process_time() - cpu0,
            n,
            n - sum(len(out[k]) for k in ("burst", "paced")),
        )
        sub.undeclare()
        pub.undeclare()
    finally:
        if session is not None:
            session.close()
        stdout, _ = child.communicate("", timeout=20)
    out["pong_cpu"] = json.loads(stdout.strip().splitlines()[-1])["cpu"]
    return out


def run(rounds: int, burst: int, paced: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        keys = str(Path(tmp) / "keys")
        ensure_keys(keys, SWARM, [0, 1], [])
        raw: dict[str, list[dict[str, Any]]] = {s: [] for s in SETTINGS}
        for _ in range(rounds):
            for setting in SETTINGS:
                raw[setting].append(_round(setting, keys, burst, paced))
    result: dict[str, Any] = {}
    for setting, runs in raw.items():
        row: dict[str, Any] = {}
        for pattern in ("burst", "paced"):
            us = np.array([x for r in runs for x in r[pattern]]) * 1e6
            row[pattern] = {"p50_us": float(np.percentile(us, 50)),
                            "p99_us": float(np.percentile(us, 99)), "n": int(us.size)}  # fmt: skip
        n = sum(r["n"] for r in runs)
        row["cpu_us_per_rtt"] = 1e6 * sum(r["ping_cpu"] + r["pong_cpu"] for r in runs) / n
        row["lost"] = sum(r["lost"] for r in runs)
        result[setting] = row
    base = result["plain"]
    for row in result.values():
        row["ratio_to_plain"] = {
            f"{pat}_{q}": row[pat][q] / base[pat][q]
            for pat in ("burst", "paced") for q in ("p50_us", "p99_us")
        } | {"cpu": row["cpu_us_per_rtt"] / base["cpu_us_per_rtt"]}  # fmt: skip
    return result


def _table(result: dict[str, Any]) -> str:
    lines = [
        "| setting | burst p50 | burst p99 | 50 Hz p50 | 50 Hz p99 | CPU/RTT | ratio p50 (50 Hz) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s, r in result.items():
        lines.append(
            f"| {s} | {r['burst']['p50_us']:.0f} µs | {r['burst']['p99_us']:.0f} µs | "
            f"{r['paced']['p50_us']:.0f} µs | {r['paced']['p99_us']:.0f} µs | "
            f"{r['cpu_us_per_rtt']:.0f} µs | {r['ratio_to_plain']['paced_p50_us']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--burst", type=int, default=1000)
    p.add_argument("--paced", type=int, default=250, help="pings at 50 Hz per round")
    p.add_argument("--out", help="folder for zenoh_security.json")
    p.add_argument("--pong", choices=SETTINGS, help=argparse.SUPPRESS)
    p.add_argument("--keys", help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.pong:
        pong(args.pong, args.keys, args.port)
        return 0
    result = run(args.rounds, args.burst, args.paced)
    print(_table(result))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "zenoh_security.json").write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
