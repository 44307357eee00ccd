"""Latency from a pose change at vehicle A's autopilot to the setpoint it causes at B's.

Simulator (in this process) → companion A → Zenoh → companion B → simulator. Two PX4
vehicles hold a formed 10 m circle; every 0.3–0.7 s (random phase against the 20 Hz
loops) vehicle A is moved 1 m north inside the simulator (as a GPS jump would move it).
The latency of one event is from that instant to the end of B's first tick whose command
changed because of it (from B's tick log: tick start + tick duration, the setpoint having
left just before). Same host, so all clocks are one CLOCK_MONOTONIC.

    python -m swarm_tools.bench.latency [--events 200] [--out out/bench] [--secure]
        [--port-base 44100] [--position-hz 50 [20 ...]]

By default an A/B in one run: periodic ticks only (``early_tick: false``), then early ticks
on an urgent neighbour state (the default), written to ``latency.json`` under ``periodic``
and ``early``, each with B's extra-tick rate (early ticks per periodic tick, and per
second). ``--secure``: instead an A/B, both with early ticks, plain then secure (mutual TLS
+ access control on the Zenoh link between A and B, keys made by
:func:`swarm_tools.keys.ensure_keys`, and MAVLink 2 signing of both autopilot links),
written to ``latency.json`` under ``plain`` and ``secure``. ``--position-hz 50 20``: one
more early leg (``early_20hz``) with the companions asking for 20 Hz position reports (the
default is the companion's, 50 Hz).

Each leg also says where each event's time went (:mod:`.latency_breakdown`): A's
autopilot's report (its send times recorded in the simulator), A's publish, B's look at the
bus and its early tick (from the ``urgent`` field of B's tick records), B's tick; with a
summary per component and the slowest tenth of the events.
"""

from __future__ import annotations

import argparse
import json
import random
import time
from pathlib import Path
from typing import Any

import numpy as np

from sim_bridge.config import FleetConfig
from sim_bridge.fleet import FleetThread
from sim_bridge.telemetry import GLOBAL_POSITION_INT
from swarm_common.identities import mavlink_key_path
from swarm_tools.bench.latency_breakdown import breakdown, detections, summary, table
from swarm_tools.fleet.processes import Processes

BASE, ZBASE = 44100, 47960  # the historical ports (--port-base 44100)
COMPANION = """
swarm: latency
auto_start: true
formation_altitude: 6
law: {radius: 10, comm_range: 100, v_max: 4, a_max: 3, safety_distance: 3}
mission: {path: {kind: waypoints, points: [[3, 0]]}}
safety: {max_speed_xy: 5, safety_distance: 3}
autopilot: {url: "udpin:127.0.0.1:%d", system_id: %d, position_rate_hz: %g}
zenoh: {mode: peer, listen: ["tcp/127.0.0.1:%d"], connect: %s, security: %s}
tick_log: %s
early_tick: %r
"""
SWARM = "latency"


def _lines(path: Path) -> list[dict[str, Any]]:
    text = path.read_text() if path.exists() else ""
    return [json.loads(x) for x in text[: text.rfind("\n") + 1].splitlines()]


def _extra_ticks(ticks: list[dict[str, Any]], t0: float, t1: float) -> dict[str, float]:
    """Early ticks between ``t0`` and ``t1``: per periodic tick and per second."""
    inside = [r for r in ticks if t0 <= r["t"] <= t1]
    early = sum(1 for r in inside if r.get("early"))
    periodic = max(len(inside) - early, 1)
    return {
        "early_ticks": early, "per_periodic_tick": early / periodic,
        "per_second": early / max(t1 - t0, 1e-9),
    }  # fmt: skip


def ports(base: int) -> tuple[int, int, int]:
    """The simulator's first port, the companions' first MAVLink port and their first Zenoh
    port for ``--port-base`` (each +1 for vehicle 1; the historical ports for 44100)."""
    return (BASE, BASE + 1000, ZBASE) if base == BASE else (base, base + 100, base + 200)


def _record_reports(ft: FleetThread) -> list[float]:
    """From now on, the times (CLOCK_MONOTONIC) at which vehicle 0's autopilot sends a
    GLOBAL_POSITION_INT: the hook runs on the simulator's loop, in the sending call."""
    sent: list[float] = []

    def hook() -> None:
        handler = ft.fleet.vehicles[0].autopilot.mavlink
        emit = handler._emit

        def recorded(msg_id: int, link: str | None = None) -> None:
            if msg_id == GLOBAL_POSITION_INT:
                sent.append(time.monotonic())
            emit(msg_id, link)

        handler._emit = recorded  # type: ignore[method-assign]

    ft.call(hook)
    return sent


def run(
    events: int, out: Path, keys: Path | None = None, early: bool = True,
    port_base: int = BASE, position_hz: float = 50.0,
) -> dict[str, Any]:  # fmt: skip
    """``keys``: fly secure (Zenoh TLS + access control, MAVLink signing) with these keys;
    ``early``: early ticks on (else periodic ticks only); ``position_hz``: the rate the
    companions ask of GLOBAL_POSITION_INT (``autopilot.position_rate_hz``)."""
    out.mkdir(parents=True, exist_ok=True)
    sim_port, mav_port, zenoh_port = ports(port_base)
    signing = {"key": str(keys / "vehicle{id}.mavlink.key")} if keys else {}
    sim = FleetConfig(
        vehicles=2, persona="px4", ready_after=1.0, tap={"capacity": 0},
        homes={"layout": "grid", "spacing": 6}, signing=signing,
        ports={"api_local": sim_port, "api_remote": mav_port, "gcs_local": None},
    )  # fmt: skip
    if keys:
        security = json.dumps({"mode": "tls", "keys": str(keys), "roster": [0, 1]})
    else:
        security = json.dumps({"mode": "plain"})
    procs = Processes(out / "latency_logs")
    logs = [out / f"latency_ticks{i}.jsonl" for i in range(2)]
    for log in logs:
        log.unlink(missing_ok=True)
    with FleetThread(sim) as ft:
        try:
            for i in range(2):
                cfg = out / f"latency_companion{i}.yaml"
                connect = json.dumps([f"tcp/127.0.0.1:{zenoh_port}"] if i else [])
                cfg.write_text(
                    COMPANION
                    % (
                        mav_port + i,
                        i + 1,
                        position_hz,
                        zenoh_port + i,
                        connect,
                        security,
                        logs[i],
                        early,
                    )
                )
                if keys:
                    key = json.dumps(str(mavlink_key_path(keys, i)))
                    text = cfg.read_text().replace("system_id:", f"signing_key: {key}, system_id:")
                    cfg.write_text(text)
                procs.start(
                    f"companion{i}", ["companion", "--config", str(cfg), "--vehicle-id", str(i)]
                )
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                states = [(_lines(p)[-1:] or [{"state": ""}])[0]["state"] for p in logs]
                if all(s == "arrived" for s in states):
                    break
                time.sleep(0.5)
            else:
                raise RuntimeError(f"the two vehicles did not form: {states}")
            time.sleep(5.0)  # settle
            reports = _record_reports(ft)
            rng = random.Random(1)
            a = ft.fleet.vehicles[0].autopilot
            stamps: list[float] = []
            for k in range(events):
                time.sleep(rng.uniform(0.3, 0.7))
                step = 1.0 if k % 2 == 0 else -1.0

                def jump(step: float = step) -> float:
                    a.state.pos[0] += step
                    return time.monotonic()

                stamps.append(ft.call(jump))
            time.sleep(1.0)
        finally:
            procs.stop(["companion0", "companion1"])
            procs.kill_all()
    ticks = _lines(logs[1])
    found = detections(stamps, ticks, threshold=0.02)
    rows = [
        breakdown(t0, reports, ticks, j)
        for t0, j in zip(stamps, found, strict=True)
        if j is not None
    ]
    lat = np.array([r["total"] for r in rows])
    extra = _extra_ticks(ticks, stamps[0] - 0.7, stamps[-1] + 1.0)
    result = {
        "events": events,
        "detected": int(lat.size),
        "latency_ms": {
            "p50": float(np.percentile(lat, 50)), "p90": float(np.percentile(lat, 90)),
            "p99": float(np.percentile(lat, 99)), "max": float(lat.max()),
        },
        "secure": keys is not None,
        "early_tick": early,
        "position_rate_hz": position_hz,
        "extra_ticks": extra,
        "control_period_ms": 50.0,
        "goal_p99_ms": 55.0,
        "event_stamps": stamps,
        "samples_ms": lat.round(2).tolist(),
        "breakdown": summary(rows, reports),
        "events_breakdown": rows,
    }  # fmt: skip
    return result


def _print(r: dict[str, Any], label: str = "") -> None:
    lat = r["latency_ms"]
    print(
        f"{label}pose change at A → setpoint at B: {r['detected']}/{r['events']} events, "
        f"p50 {lat['p50']:.1f} ms, p90 {lat['p90']:.1f} ms, p99 {lat['p99']:.1f} ms, "
        f"max {lat['max']:.1f} ms (goal p99 < {r['goal_p99_ms']:.0f} ms); early ticks "
        f"{r['extra_ticks']['per_periodic_tick']:.3f} per periodic tick "
        f"({r['extra_ticks']['per_second']:.2f}/s); position reports "
        f"{r['position_rate_hz']:g} Hz",
        flush=True,
    )
    for line in table(r["breakdown"]):
        print(f"{label}  {line}", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--events", type=int, default=200, help="pose changes")
    p.add_argument("--out", type=Path, default=Path("out/bench"))
    p.add_argument(
        "--secure", action="store_true", help="A/B: plain, then TLS + ACL + MAVLink signing"
    )
    p.add_argument(
        "--port-base", type=int, default=BASE,
        help="the simulator's ports; the companions' MAVLink ports +100, Zenoh's +200 "
        f"(default {BASE}: the historical {BASE}, {BASE + 1000}, {ZBASE})",
    )  # fmt: skip
    p.add_argument(
        "--position-hz", type=float, nargs="+", default=[50.0],
        help="the GLOBAL_POSITION_INT rate the companions ask for (autopilot.position_rate_hz):"
        " periodic and early legs at the first, one more early leg at each further rate",
    )  # fmt: skip
    args = p.parse_args()
    at = {"port_base": args.port_base}
    first, *more = args.position_hz
    if not args.secure:
        both = {
            "periodic": run(args.events, args.out, early=False, position_hz=first, **at),
            "early": run(args.events, args.out, position_hz=first, **at),
        }
        for hz in more:
            both[f"early_{hz:g}hz"] = run(args.events, args.out, position_hz=hz, **at)
        for label, r in both.items():
            _print(r, f"[{label}] ")
        (args.out / "latency.json").write_text(json.dumps(both, indent=1))
        return
    from swarm_tools.keys import ensure_keys

    keys = args.out / "latency_keys"
    ensure_keys(keys, SWARM, [0, 1])
    both = {
        "plain": run(args.events, args.out, position_hz=first, **at),
        "secure": run(args.events, args.out, keys, position_hz=first, **at),
    }
    for label, r in both.items():
        _print(r, f"[{label}] ")
    (args.out / "latency.json").write_text(json.dumps(both, indent=1))


if __name__ == "__main__":
    main()
