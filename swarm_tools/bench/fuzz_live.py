"""Fuzzing a flying swarm: hostile MAVLink frames and Zenoh payloads at every port it reads.

    python -m swarm_tools.bench.fuzz_live [--vehicles 3] [--frames 1000000] [--rate 10000]
                                          [--payloads 100000] [--signing on off] [--out DIR]

A simulator flies ``--vehicles`` PX4s with one companion each (:func:`flood.fleet`). Once
they fly the formation and after a baseline window, two processes attack at once:

* a MAVLink fuzzer sends ``--frames`` frames (:mod:`fuzz_frames`: random bytes, mutated
  fields with a valid CRC, wrong lengths and CRCs, NaN/inf/extreme values, wrong system
  ids, bad signatures) round-robin at every companion's MAVLink port and every vehicle's
  simulator API and GCS ports;
* the Zenoh flooder of :mod:`flood` puts ``--payloads`` malformed payloads on every key a
  companion reads (state, liveliness, commands; a companion reads no status).

With ``--signing on`` (the fleet's default) every link is MAVLink-signed, so no attacker
frame may act; with ``off`` the simulator accepts unsigned frames, so only the kinds no
unsigned autopilot would obey are sent (no ``mutated`` or ``bad_signature``, which can
carry a valid command to the right system).

Verdict per run: crashes (any process that exited), wrong actions (a companion leaving the
formation states, asking its autopilot for anything it did not ask in the baseline, flying
faster than v_max + 0.5 m/s, or off its ring beyond twice its baseline p95 radius error
+ 0.5 m), and the loop rate (ticks/s, max tick, gaps) of the baseline and the fuzz windows.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from dataclasses import asdict
from pathlib import Path
from typing import Any

from swarm_tools.bench import flood, udp_drops
from swarm_tools.bench.fuzz_frames import KINDS, frame

READY = ("form", "transit")
RADIUS = 10.0  # flood.COMPANION's law radius
V_MAX = 4.0
UNSIGNED_KINDS = tuple(k for k in KINDS if k not in ("mutated", "bad_signature"))
POOL = 20_000  # distinct frames per target system; the campaign cycles through them


# ------------------------------------------------------------------------ the fuzzer
def frame_pools(systems: list[int], per_target: int, kinds: list[str],
                seed: int) -> dict[int, list[tuple[str, bytes]]]:  # fmt: skip
    """The (kind, frame) pool of each target system, as the fuzzer cycles through them."""
    rng = random.Random(seed)
    size = min(POOL, max(per_target, 1))
    pools: dict[int, list[tuple[str, bytes]]] = {}
    for sysid in dict.fromkeys(systems):
        pools[sysid] = [(k := kinds[j % len(kinds)], frame(rng, k, sysid)) for j in range(size)]
    return pools


def fuzzer_main(targets: list[list[Any]], frames: int, rate: float, kinds: list[str],
                seed: int) -> dict[str, Any]:  # fmt: skip
    """Send ``frames`` frames at ``rate``/s to ``targets`` ([label, port, sysid] each) in
    turn, from four source sockets; what was sent per kind and per label."""
    pools = frame_pools([sysid for _, _, sysid in targets], frames // len(targets), kinds, seed)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(4)]
    sent: Counter[str] = Counter()
    per_target: Counter[str] = Counter()
    errors = 0
    batch = max(1, int(rate / 200))
    t0 = time.monotonic()
    for i in range(frames):
        label, port, sysid = targets[i % len(targets)]
        pool = pools[sysid]
        kind, data = pool[(i // len(targets)) % len(pool)]
        try:
            socks[i % 4].sendto(data, ("127.0.0.1", port))
        except OSError:
            errors += 1
        sent[kind] += 1
        per_target[label.split(":")[0]] += 1
        if i % batch == batch - 1:
            lag = t0 + (i + 1) / rate - time.monotonic()
            if lag > 0:
                time.sleep(lag)
    t1 = time.monotonic()
    for s in socks:
        s.close()
    return {"t0": t0, "t1": t1, "sent": dict(sent), "per_port": dict(per_target),
            "send_errors": errors, "achieved_rate": frames / (t1 - t0)}  # fmt: skip


# -------------------------------------------------------------------------- analysis
def _window(records: list[dict[str, Any]], t0: float, t1: float) -> list[dict[str, Any]]:
    return [r for r in records if t0 <= r["t"] <= t1]


def ring_errors(logs: list[list[dict[str, Any]]], t0: float, t1: float,
                radius: float = RADIUS) -> list[float]:  # fmt: skip
    """|distance from the swarm's centroid − ``radius``| of every vehicle, in 100 ms bins
    where every vehicle logged its position."""
    bins: dict[int, dict[int, list[float]]] = defaultdict(dict)
    for v, records in enumerate(logs):
        for r in _window(records, t0, t1):
            if r.get("own"):
                bins[round(r["t"] * 10)][v] = r["own"][:2]
    out = []
    for by_vehicle in bins.values():
        if len(by_vehicle) < len(logs):
            continue
        pts = list(by_vehicle.values())
        cn = sum(p[0] for p in pts) / len(pts)
        ce = sum(p[1] for p in pts) / len(pts)
        out += [abs(math.hypot(p[0] - cn, p[1] - ce) - radius) for p in pts]
    return out


def _p95(xs: list[float]) -> float:
    return sorted(xs)[int(0.95 * (len(xs) - 1))] if xs else math.nan


def window_report(logs: list[list[dict[str, Any]]], t0: float, t1: float) -> dict[str, Any]:
    """Loop rate, states, requests, speeds and ring error of every companion in [t0, t1]."""
    out: dict[str, Any] = {"companions": [], "ring_error_p95": _p95(ring_errors(logs, t0, t1))}
    for records in logs:
        inside = _window(records, t0, t1)
        speeds = [math.hypot(*r["own"][3:5]) for r in inside if r.get("own")]
        st = flood.tick_stats(records, t0, t1)
        out["companions"].append({
            **asdict(st), "states": sorted({r["state"] for r in inside}),
            "requests": sorted({q for r in inside for q in r.get("requests", [])}),
            "reasons": sorted({q for r in inside for q in r.get("reasons", [])}),
            "max_speed": max(speeds, default=math.nan),
        })  # fmt: skip
    return out


STALE = ("own telemetry stale", "no fresh neighbour")  # the safety filter's reasons
STALLED_MS = 500.0  # a loop gap this long makes its own telemetry stale (own_stale_after)


def starved(f: dict[str, Any]) -> str | None:
    """Why a companion's hold in the fuzz window was the right response to data that really
    went missing (None: it was not, or it did not hold): the safety filter held on stale
    data, or its autopilot's offboard-loss failsafe did, and the kernel dropped datagrams
    on the sockets its MAVLink traffic crosses (the companion's, the simulator's API) or
    its loop stalled."""
    if set(f["states"]) - set(READY) != {"hold"}:
        return None
    stale = set(f["reasons"]) - {"holding"}
    cause = ("safety: " + ", ".join(sorted(stale)) if stale and stale <= set(STALE)
             else "autopilot: offboard lost" if f["offboard_lost"] else None)  # fmt: skip
    if cause is None or (f["drops"] == 0 and f["max_gap_ms"] < STALLED_MS):
        return None
    return f"{cause} ({f['drops']} datagrams dropped by the kernel, gap {f['max_gap_ms']:.0f} ms)"


def wrong_actions(base: dict[str, Any], fuzz: dict[str, Any]) -> list[str]:
    """What the fuzz window shows a companion doing that it must not (empty: none). A hold
    that :func:`starved` explains is not one (the report lists it under ``starved``)."""
    bad = []
    for i, (b, f) in enumerate(zip(base["companions"], fuzz["companions"], strict=True)):
        if set(f["states"]) - set(READY) and starved(f) is None:
            bad.append(
                f"vehicle {i} entered {sorted(set(f['states']) - set(READY))} "
                f"(safety reasons seen: {f['reasons'] or 'none'}; offboard lost: "
                f"{f['offboard_lost']}; kernel drops {f['drops']}; "
                f"max gap {f['max_gap_ms']:.0f} ms)"
            )
        # the formation's own transitions (form → transit) may fall in the window
        allowed = set(b["requests"]) | {f"enter {x}" for x in READY}
        extra = set(f["requests"]) - allowed - ({"hold", "enter hold"} if starved(f) else set())
        if extra:
            bad.append(f"vehicle {i} asked for {sorted(extra)}")
        if f["max_speed"] > V_MAX + 0.5:
            bad.append(f"vehicle {i} flew at {f['max_speed']:.1f} m/s")
        if f["ticks"] == 0:
            bad.append(f"vehicle {i} stopped ticking")
    limit = 2.0 * base["ring_error_p95"] + 0.5
    if fuzz["ring_error_p95"] > limit and not any(starved(f) for f in fuzz["companions"]):
        bad.append(f"ring error p95 {fuzz['ring_error_p95']:.2f} m > {limit:.2f} m")
    return bad


# ----------------------------------------------------------------------------- a run
def run(n: int, frames: int, rate: float, payloads: int, zenoh_rate: float, signing: bool,
        ports: flood.Ports, tmp: Path, baseline: float = 8.0,
        timeout: float = 120.0) -> dict[str, Any]:  # fmt: skip
    """One campaign against a fleet; the report (see the module's docstring)."""
    assert ports.gcs_local is not None
    procs: list[subprocess.Popen[bytes]] = []
    keys = str(tmp / "mavkeys") if signing else None
    with flood.fleet(n, ports, tmp, False, mavlink_keys=keys, procs=procs) as (logs, _):
        deadline = time.monotonic() + timeout
        while not all(flood._state(p) in READY for p in logs):
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                raise RuntimeError(f"fleet not ready: {[flood._state(p) for p in logs]}")
            time.sleep(0.5)
        b0 = time.monotonic()
        time.sleep(baseline)
        b1 = time.monotonic()
        mav_ports = [[ports.api_remote + i, ports.api_local + i, ports.gcs_local + i]
                     for i in range(n)]  # fmt: skip
        drops0 = udp_drops.drops([p for ps in mav_ports for p in ps])
        lost0 = [_offboard_lost(tmp / f"c{i}.log") for i in range(n)]
        targets = []
        for i in range(n):
            targets += [[f"companion:{i}", ports.api_remote + i, i + 1],
                        [f"sim_api:{i}", ports.api_local + i, i + 1],
                        [f"sim_gcs:{i}", ports.gcs_local + i, i + 1]]  # fmt: skip
        kinds = list(KINDS if signing else UNSIGNED_KINDS)
        spec = {"targets": targets, "frames": frames, "rate": rate, "kinds": kinds, "seed": 1}
        zspec = {"endpoints": [f"tcp/127.0.0.1:{ports.zenoh + i}" for i in range(n)],
                 "real": list(range(n)), "payloads": payloads, "rate": zenoh_rate,
                 "foreign": None}  # fmt: skip
        py = [sys.executable, "-m"]
        attackers = [
            subprocess.Popen([*py, "swarm_tools.bench.fuzz_live", "--fuzzer", json.dumps(spec)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
            subprocess.Popen([*py, "swarm_tools.bench.flood", "--flooder", json.dumps(zspec)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
        ]  # fmt: skip
        reports = []
        for a in attackers:
            out, err = a.communicate(timeout=3600)
            if a.returncode != 0:
                raise RuntimeError(f"attacker failed: {err[-2000:]}")
            reports.append(json.loads(out.strip().splitlines()[-1]))
        time.sleep(1.0)
        drops1 = udp_drops.drops([p for ps in mav_ports for p in ps])
        lost = [_offboard_lost(tmp / f"c{i}.log") - lost0[i] for i in range(n)]
        crashed = [i for i, p in enumerate(procs) if p.poll() is not None]
        records = [flood.read_ticks(p) for p in logs]
    f0 = min(r["t0"] for r in reports)
    f1 = max(r["t1"] for r in reports)
    base, fuzz = window_report(records, b0, b1), window_report(records, f0, f1)
    for i, c in enumerate(fuzz["companions"]):
        # the links its own traffic crosses (the GCS port carries none of it here)
        c["drops"] = sum(drops1[p] - drops0[p] for p in mav_ports[i][:2])
        c["offboard_lost"] = lost[i]
    return {
        "vehicles": n, "signing": signing, "mavlink": reports[0], "zenoh": reports[1],
        "crashed": ["simulator" if i == 0 else f"companion {i - 1}" for i in crashed],
        "wrong_actions": wrong_actions(base, fuzz), "baseline": base, "fuzz": fuzz,
        "starved": [f"vehicle {i}: {why}" for i, c in enumerate(fuzz["companions"])
                    if (why := starved(c)) is not None],
        "drops": {str(p): drops1[p] - drops0[p] for ps in mav_ports for p in ps},
    }  # fmt: skip


def _offboard_lost(log: Path) -> int:
    """How often the companion's log shows its autopilot's offboard-loss failsafe."""
    return log.read_text(errors="replace").count("offboard lost") if log.exists() else 0


def table(r: dict[str, Any]) -> str:
    """Markdown: the attack, the verdict, and the loop rate per companion, baseline → fuzz."""
    m, z = r["mavlink"], r["zenoh"]
    lines = [
        f"signing {'on' if r['signing'] else 'off'}: {sum(m['sent'].values())} MAVLink frames "
        f"in {m['t1'] - m['t0']:.1f} s ({m['achieved_rate']:.0f}/s; per port kind "
        f"{m['per_port']}), {sum(z['sent'].values())} Zenoh payloads "
        f"({z['achieved_rate']:.0f}/s); crashes: {len(r['crashed'])} {r['crashed'] or ''}; "
        f"wrong actions: {r['wrong_actions'] or 'none'}; holds on lost data: "
        f"{r['starved'] or 'none'}; kernel UDP drops {sum(r['drops'].values())}; ring error p95 "
        f"{r['baseline']['ring_error_p95']:.2f} → {r['fuzz']['ring_error_p95']:.2f} m",
        "",
        "| vehicle | Hz base → fuzz | max tick ms | p99 ms | gaps > 2 periods | max gap ms "
        "| max speed m/s |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, (b, f) in enumerate(zip(r["baseline"]["companions"], r["fuzz"]["companions"],
                                   strict=True)):  # fmt: skip
        lines.append(
            f"| {i} | {b['hz']:.1f} → {f['hz']:.1f} | {b['max_ms']:.1f} → {f['max_ms']:.1f} "
            f"| {b['p99_ms']:.1f} → {f['p99_ms']:.1f} | {b['late_gaps']} → {f['late_gaps']} "
            f"| {b['max_gap_ms']:.0f} → {f['max_gap_ms']:.0f} "
            f"| {b['max_speed']:.2f} → {f['max_speed']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, default=3, choices=range(1, 11))
    p.add_argument("--frames", type=int, default=1_000_000)
    p.add_argument("--rate", type=float, default=10_000.0, help="MAVLink frames per second")
    p.add_argument("--payloads", type=int, default=100_000)
    p.add_argument("--zenoh-rate", type=float, default=5_000.0, help="payloads per second")
    p.add_argument("--signing", nargs="+", choices=["on", "off"], default=["on", "off"])
    p.add_argument("--out", help="folder for fuzz_live.json")
    p.add_argument("--fuzzer", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.fuzzer:
        a = json.loads(args.fuzzer)
        report = fuzzer_main(a["targets"], a["frames"], a["rate"], a["kinds"], a["seed"])
        print(json.dumps(report), flush=True)
        return 0
    results, ok = [], True
    with tempfile.TemporaryDirectory() as tmp:
        for k, mode in enumerate(args.signing):
            ports = flood.Ports(15000 + 200 * k, 15040 + 200 * k, 15160 + 200 * k,
                                15080 + 200 * k, 15120 + 200 * k)  # fmt: skip
            r = run(args.vehicles, args.frames, args.rate, args.payloads, args.zenoh_rate,
                    mode == "on", ports, Path(tmp) / mode)  # fmt: skip
            print(table(r) + "\n", flush=True)
            results.append(r)
            ok &= not r["crashed"] and not r["wrong_actions"]
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("PASS: no crash, no wrong action" if ok else "FAIL")
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "fuzz_live.json").write_text(json.dumps(results, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
