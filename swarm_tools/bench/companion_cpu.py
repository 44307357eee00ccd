"""CPU of one companion at 20 Hz with 25 neighbours (issue 4 §8).

    python -m swarm_tools.bench.companion_cpu [--seconds 20]

A simulator process runs one PX4 vehicle; a feeder process publishes 24 more vehicles
(liveliness tokens and 20 Hz states on a ring of 25, one slot left for the real one); the
companion flies the real vehicle into that ring. Once it has formed, its CPU time is read
from /proc over ``--seconds`` and reported as a fraction of one core, with its loop overruns.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

N_FAKE = 24
RADIUS = 15.0
SWARM = "cpubench"
PROFILE = (
    os.environ.get("COMPANION_PROFILE", "").split() if os.environ.get("COMPANION_PROFILE") else []
)


def _feeder(endpoint: str, seconds: float) -> None:
    import zenoh

    from companion.bus import codec
    from companion.bus.security import ZenohSecurity
    from companion.bus.vocabulary import SwarmKeys
    from companion.bus.zenoh_bus import zenoh_config
    from companion.config import ZenohConfig

    keys = SwarmKeys(SWARM)
    plain = ZenohConfig(connect=[endpoint], security=ZenohSecurity(mode="plain"))
    session = zenoh.open(zenoh_config(plain, "operator", SWARM))
    tokens = [session.liveliness().declare_token(keys.alive(100 + k)) for k in range(N_FAKE)]
    pubs = [session.declare_publisher(keys.state(100 + k)) for k in range(N_FAKE)]
    start = time.monotonic()
    seq = 0
    while time.monotonic() - start < seconds:
        seq += 1
        for k, pub in enumerate(pubs):
            a = 2 * math.pi * (k + 1) / (N_FAKE + 1)
            pos = (RADIUS * math.cos(a), RADIUS * math.sin(a), -8.0)
            msg = codec.StateMsg(100 + k, 1, seq, time.monotonic(), pos, (0.0, 0.0, 0.0), 0.0,
                                 0.0, 0, 0, codec.FORMED)  # fmt: skip
            pub.put(codec.encode(msg))
        time.sleep(0.05)
    for t in tokens:
        t.undeclare()
    for p in pubs:
        p.undeclare()
    session.close()


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _state(tick_log: Path) -> str:
    text = tick_log.read_text() if tick_log.exists() else ""
    lines = text[: text.rfind("\n") + 1].splitlines()
    return json.loads(lines[-1])["state"] if lines else "none"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    (tmp / "fleet.yaml").write_text(
        "vehicles: 1\npersona: px4\nready_after: 1\n"
        "ports: {api_local: 36580, api_remote: 36540, gcs_local: null}\n"
    )
    (tmp / "companion.yaml").write_text(
        f"swarm: {SWARM}\nauto_start: true\nformation_altitude: 8\n"
        f"law: {{radius: {RADIUS}, comm_range: 200, v_max: 4, a_max: 3, safety_distance: 1}}\n"
        "mission: {path: {kind: line, start: [0, 0], end: [1000, 0], spacing: 10},"
        " transit_speed: 0.5}\n"
        "safety: {safety_distance: 1}\n"
        "zenoh: {security: {mode: plain}}\n"  # the fake neighbours have no certificates
    )
    py = sys.executable
    procs = [
        subprocess.Popen(
            [py, "-m", "swarm_tools.cli", "sim", "--config", str(tmp / "fleet.yaml")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    tick_log = Path(os.environ.get("COMPANION_TICK_LOG", tmp / "tick.jsonl"))
    try:
        comp = subprocess.Popen(
            [py, *PROFILE, "-m", "swarm_tools.cli", "companion", "--config",
             str(tmp / "companion.yaml"), "--vehicle-id", "0", "--mavlink",
             "udpin:127.0.0.1:36540", "--zenoh-listen", "tcp/127.0.0.1:47700", "--tick-log",
             str(tick_log)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        procs.append(comp)
        feeder = subprocess.Popen(
            [
                py,
                "-c",
                f"from swarm_tools.bench.companion_cpu import _feeder; "
                f"_feeder('tcp/127.0.0.1:47700', {args.seconds + 90})",
            ]
        )
        procs.append(feeder)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and _state(tick_log) not in ("form", "transit"):
            time.sleep(0.5)
        print(f"companion state: {_state(tick_log)}", flush=True)
        time.sleep(3.0)
        c0, w0 = _cpu_seconds(comp.pid), time.monotonic()
        n0 = len(tick_log.read_text().splitlines())
        time.sleep(args.seconds)
        c1, w1 = _cpu_seconds(comp.pid), time.monotonic()
        lines = tick_log.read_text().splitlines()
        used = [len(json.loads(x)["neighbours"]) for x in lines[n0:-1]]
        print(f"neighbours used per tick: median {sorted(used)[len(used) // 2]} (of {N_FAKE})")
        print(
            f"ticks: {len(lines) - n0} in {w1 - w0:.1f} s ({(len(lines) - n0) / (w1 - w0):.1f} Hz)"
        )
        print(f"companion CPU: {100 * (c1 - c0) / (w1 - w0):.2f} % of one core")
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


if __name__ == "__main__":
    main()
