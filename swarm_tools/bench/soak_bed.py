"""The soak on the multi-host test bed (root): a long flight with a fault every minute.

    python -m swarm_tools.bench.soak --bed --minutes 30 [--vehicles 10] [--prefix swnbk]
        [--faults kill,freeze,loss,partition] [--config F] [--delay S] [--out DIR]

The fleet file (default ``config/fleet_demo.yaml``) flies a line long enough for the soak at
0.5 m/s, one vehicle per network namespace (:func:`swarm_tools.netbed.run.fly`, the
bed's launcher and restart policy); ``--delay S`` puts every Zenoh link behind the bed's
relay hub (:mod:`swarm_tools.netbed.hub`, S s one way). Once every vehicle is in ``form``
or ``transit``, this process (in the root namespace; the pid namespace is shared, so it
sees and signals every child) runs the schedule of :mod:`swarm_tools.bench.soak_rules`:

* ``kill``: SIGKILL the companion; the fleet's restart policy starts it again;
* ``freeze``: SIGSTOP the companion for 5 s, then SIGCONT;
* ``loss``: 50 % loss both ways on the vehicle's host (its radio links, not its autopilot's)
  for 10 s (:func:`swarm_tools.netbed.impair.set_loss`);
* ``partition``: the two halves cut for 10 s, then healed (:class:`Timeline`'s cut/heal);
* ``telemetry``: the simulator freezes that vehicle's telemetry for 5 s (its control port,
  reached on the simulator host's loopback).

Three times a minute the RSS, fds and CPU time of every process of the flight are sampled:
the launcher, simulator, companions and routers, found in ``/proc`` by the flight's folder in
their command lines, and the relay hub by the bed's namespaces (``PREFIX-…``) in its own
(:func:`member`); each one's mean CPU share is in the table. Per minute: recovered after s
(from the fault's start), the smallest separation, the ring's p95 radius error and the
vehicle farthest off it (last 15 s), the progress spread, the states. The verdict is
:func:`soak_rules.verdict` (its resources clause holds for the relay hub too).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path as FsPath
from typing import Any

from sim_bridge.control import TOKEN_NAME, ensure_token_file, read_token_file
from swarm_common.config import load_model, model_from_mapping
from swarm_tools.bench import soak_rules
from swarm_tools.bench.fuzz_live import READY, _p95, ring_errors
from swarm_tools.bench.soak import sample, worst_and_spread
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.progress import SwarmSummary
from swarm_tools.netbed import impair
from swarm_tools.netbed.bed import cleanup, namespaces
from swarm_tools.netbed.plan import Plan, make_plan
from swarm_tools.netbed.run import fly
from swarm_tools.netbed.schedule import Scenario, Timeline

SPEED = 0.5  # m/s of transit
CONTROL_PORT = 14600  # the simulator's control port, on its host's loopback
KEEP_S = 90.0  # s of tick records kept in memory


def long_fleet(
    cfg: FleetRunConfig, minutes: float, vehicles: int, token: FsPath | None = None
) -> FleetRunConfig:
    """``cfg`` flying a line for ``minutes`` + 5 at :data:`SPEED`, its geofence around it,
    the simulator's control port on (its secret in the file ``token``), no animation."""
    data = cfg.model_dump(mode="json")
    mission = data["companion"]["mission"]
    x0, y0 = mission["path"]["start"]
    length = SPEED * 60.0 * (minutes + 5.0)
    mission["path"] = {**mission["path"], "end": [x0 + length, y0], "kind": "line"}
    mission["transit_speed"] = SPEED
    radius = data["companion"]["law"]["radius"]
    fence = data["companion"]["safety"]["geofence"]
    fence["centre"] = [x0 + length / 2.0, y0]
    fence["radius"] = length / 2.0 + radius + 60.0
    data["sim"]["control_port"] = CONTROL_PORT
    data["sim"]["control_token"] = None if token is None else str(token)
    data["sim"]["battery_minutes"] = minutes + 30.0  # a 25-min pack ended the first 30-min soak
    over = {"vehicles": vehicles, "animation": False, "time_limit": 60.0 * (minutes + 15.0)}
    return model_from_mapping({**data, **over}, FleetRunConfig, "soak")


def processes(out: FsPath, prefix: str) -> dict[str, int]:
    """The flight's processes (name -> pid) on the bed named ``prefix`` (:func:`member`)."""
    mark = str(out.resolve())
    found: dict[str, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            args = FsPath(f"/proc/{entry}/cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        name = member(args.split("\0"), mark, prefix)
        if name is not None:
            found[name] = int(entry)
    return found


def member(argv: list[str], mark: str, prefix: str) -> str | None:
    """The name of a process of the flight in folder ``mark`` on the bed named ``prefix``, or
    None: one whose command line names the folder (not an ``ip netns exec`` wrapper), or a
    relay whose ``--link`` names one of the bed's namespaces (the hub's command line has no
    folder in it)."""
    if not argv or argv[0] == "ip":
        return None
    if any(mark in a for a in argv):
        return _name(argv, mark)
    links = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--link"]
    relay = any("swarm_tools.netbed.hub" in a or "swarm_tools.netbed.relay" in a for a in argv)
    if relay and any(ns.startswith(f"{prefix}-") for ns in links):
        return _name(argv, mark)
    return None


def _name(argv: list[str], mark: str) -> str | None:
    text = " ".join(argv)
    if "swarm_tools.netbed.launch" in text:
        return "launcher"
    if "swarm_tools.netbed.hub" in text:
        return "relay hub"
    if "swarm_tools.netbed.relay" in text:
        return f"relay {argv[argv.index('--listen') + 1]}" if "--listen" in argv else "relay"
    for i, a in enumerate(argv):
        if a == "--config" and i + 1 < len(argv):
            stem = FsPath(argv[i + 1]).stem
            if stem == "sim":
                return "simulator"
            if stem.startswith("companion"):
                return f"companion {stem.removeprefix('companion')}"
    if "router" in argv and "--router-id" in argv:
        return f"router {argv[argv.index('--router-id') + 1]}"
    return None


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, s (NaN when it is gone)."""
    try:
        stat = FsPath(f"/proc/{pid}/stat").read_text()
        fields = stat[stat.rindex(")") + 2 :].split()  # the name may hold spaces
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return math.nan


class TickTail:
    """A live tick log read on from where it was last read; the last :data:`KEEP_S` s."""

    def __init__(self, path: FsPath) -> None:
        self.path, self.offset = path, 0
        self.records: list[dict[str, Any]] = []

    def poll(self) -> list[dict[str, Any]]:
        try:
            with open(self.path, "rb") as f:
                f.seek(self.offset)
                chunk = f.read()
        except OSError:
            return self.records
        end = chunk.rfind(b"\n") + 1
        self.offset += end
        for line in chunk[:end].splitlines():
            try:
                self.records.append(json.loads(line))
            except ValueError:
                continue
        if self.records:
            keep = self.records[-1]["t"] - KEEP_S
            self.records = [r for r in self.records if r["t"] >= keep]
        return self.records


def recovered(tails: list[TickTail], now: float) -> bool:
    """Every companion ticked in the last second, in a formation state."""
    for tail in tails:
        recs = tail.poll()
        if not recs or recs[-1]["state"] not in READY or now - recs[-1]["t"] > 1.0:
            return False
    return True


def sim_control(plan: Plan, request: dict[str, Any], token: FsPath) -> bool:
    """Send the simulator's control port ``request`` from its host (its loopback), with the
    secret in the file ``token``: given on standard input, never in a command line (which any
    local user may read in /proc)."""
    request = {**request, "token": read_token_file(token)}
    code = (
        "import json,socket,sys;s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM);"
        "s.settimeout(3);s.sendto(sys.stdin.read().encode(),('127.0.0.1',int(sys.argv[1])));"
        "print(json.loads(s.recv(65536)).get('ok'))"
    )
    cmd = ["ip", "netns", "exec", plan.host("sim").netns, sys.executable, "-c", code,
           str(CONTROL_PORT)]  # fmt: skip
    done = subprocess.run(
        cmd, input=json.dumps(request), capture_output=True, text=True, timeout=10, check=False
    )
    return done.stdout.strip() == "True"


class Soak:
    """The schedule's faults, the samples and the per-minute rows of one bed flight."""

    def __init__(self, cfg: FleetRunConfig, plan: Plan, out: FsPath,
                 faults: list[soak_rules.Planned]) -> None:  # fmt: skip
        self.cfg, self.plan, self.out, self.faults = cfg, plan, out, faults
        self.prefix = plan.prefix
        n = cfg.vehicles
        self.tails = [TickTail(out / "logs" / f"ticks{i}.jsonl") for i in range(n)]
        self.timeline = Timeline(Scenario(), plan, n)
        self.rows: list[dict[str, Any]] = []
        self.samples: soak_rules.Samples = {}
        self.notes: list[str] = []
        self.summary: SwarmSummary | None = None
        self.flight_over = threading.Event()
        self.t_start = math.nan

    def show(self, summary: SwarmSummary, elapsed: float, remaining: float | None) -> None:
        self.summary = summary

    def take(self) -> None:
        t = time.monotonic() - self.t_start
        for name, pid in sorted(processes(self.out, self.prefix).items()):
            rss, fds = sample(pid)
            self.samples.setdefault(name, []).append((t, rss, fds, cpu_seconds(pid)))

    def wait_until(self, t: float) -> bool:
        """Sleep until monotonic ``t``; False if the flight ended first."""
        return not self.flight_over.wait(max(0.0, t - time.monotonic()))

    def formed(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        n = self.cfg.vehicles
        while time.monotonic() < deadline and not self.flight_over.is_set():
            s = self.summary
            if s is not None and s.states.get("form", 0) + s.states.get("transit", 0) == n:
                return True
            time.sleep(0.5)
        return False

    def run(self) -> None:
        if not self.formed(self.cfg.ready_timeout + 180.0):
            self.notes.append("the fleet never formed")
            return
        self.t_start = time.monotonic()
        self.take()
        for f in self.faults:
            m0 = self.t_start + f.at_s - soak_rules.FIRST_AT_S
            if not self.wait_until(self.t_start + f.at_s):
                self.notes.append(f"the flight ended before minute {f.minute}")
                return
            self.take()
            f0 = time.monotonic()
            self.inject(f)
            rec = None
            while self.wait_until(min(m0 + 60.0, time.monotonic() + 0.25)):
                now = time.monotonic()
                if now >= m0 + 60.0:
                    break
                if rec is None and recovered(self.tails, now):
                    rec = now - f0
                if now > m0 + 40.0 and len(self.samples.get("simulator", [])) < 3 * f.minute:
                    self.take()
            self.take()
            self.rows.append(self.row(f, m0, rec))
            print(json.dumps(self.rows[-1]), flush=True)

    def row(self, f: soak_rules.Planned, m0: float, rec: float | None) -> dict[str, Any]:
        records = [t.poll() for t in self.tails]
        radius = self.cfg.companion.law.radius
        worst, worst_m, spread = worst_and_spread(records, m0 + 45.0, m0 + 60.0, radius)
        running = processes(self.out, self.prefix)
        missing = [i for i in range(self.cfg.vehicles) if f"companion {i}" not in running]
        return {
            "minute": f.minute, "fault": f.kind, "vehicle": f.vehicle, "recovered_s": rec,
            "min_separation_m": soak_rules.min_separation(records, m0, m0 + 60.0),
            "ring_p95_m": _p95(ring_errors(records, m0 + 45.0, m0 + 60.0, radius)),
            "worst": worst, "worst_m": worst_m, "s_spread_m": spread, "missing": missing,
            "states": sorted({r[-1]["state"] for r in records if r}),
        }  # fmt: skip

    def inject(self, f: soak_rules.Planned) -> None:
        """Start fault ``f`` and end it (blocking for its duration)."""
        v = f.vehicle
        if f.kind == "partition":
            self.timeline.cut()
            try:
                time.sleep(f.duration_s)
            finally:
                self.timeline.heal()
            return
        assert v is not None
        netns = self.plan.vehicle(v).netns
        if f.kind == "loss":
            impair.set_loss(netns, 0.5, seed=f.minute, incoming=True)
            try:
                time.sleep(f.duration_s)
            finally:
                impair.clear(netns, impair.LOSS_PRIO)
        elif f.kind == "telemetry":
            req = {"vehicle": v, "fault": "telemetry_freeze"}
            if not sim_control(self.plan, {**req, "on": True}, self.out / TOKEN_NAME):
                self.notes.append(f"minute {f.minute}: the simulator refused the telemetry fault")
            time.sleep(f.duration_s)
            sim_control(self.plan, {**req, "on": False}, self.out / TOKEN_NAME)
        else:
            pid = processes(self.out, self.prefix).get(f"companion {v}")
            if pid is None:
                self.notes.append(f"minute {f.minute}: companion {v} not found")
            elif f.kind == "kill":
                os.kill(pid, signal.SIGKILL)
            else:
                os.kill(pid, signal.SIGSTOP)
                try:
                    time.sleep(f.duration_s)
                finally:
                    os.kill(pid, signal.SIGCONT)

    def worker(self, stop: threading.Event) -> None:
        try:
            self.run()
        except Exception as err:  # reported; the flight still stops in order
            self.notes.append(f"soak error: {err!r}")
        finally:
            stop.set()


def soak_bed(cfg: FleetRunConfig, minutes: int, out: FsPath, prefix: str,
             faults: tuple[str, ...], delay: float = 0.0) -> dict[str, Any]:  # fmt: skip
    """Fly ``cfg`` on a bed named ``prefix`` with the schedule (``delay`` > 0: through the
    relay hub); the rows, samples, verdict."""
    plan = make_plan(cfg.vehicles, len(cfg.zenoh.router_ids()), prefix)
    soak = Soak(cfg, plan, out, soak_rules.schedule(minutes, cfg.vehicles, faults))
    stop = threading.Event()
    worker = threading.Thread(target=soak.worker, args=(stop,), daemon=True)
    worker.start()
    try:
        res = fly(cfg, out, Scenario(delay=delay), stop, soak.show, lambda line: None, prefix)
    finally:
        soak.flight_over.set()
        worker.join(30.0)
        cleanup(prefix)
    safety = min(cfg.companion.law.safety_distance, cfg.companion.safety.safety_distance)
    why = soak_rules.verdict(soak.rows, soak.samples, safety) + soak.notes
    if len(soak.rows) < minutes:
        why.append(f"{len(soak.rows)} of {minutes} minutes flown ({res.flight.reason})")
    return {"vehicles": cfg.vehicles, "minutes": minutes, "prefix": prefix, "delay_s": delay,
            "rows": soak.rows,
            "samples": soak.samples, "safety_distance_m": safety, "flight": res.flight.reason,
            "dropped": res.dropped, "failed": why, "left": namespaces(prefix)}  # fmt: skip


def table(r: dict[str, Any]) -> str:
    """The per-minute table and the resources table (Markdown)."""

    def f(x: Any, d: int = 2) -> str:
        return f"{x:.{d}f}" if isinstance(x, float) and math.isfinite(x) else str(x)

    lines = ["| minute | fault | vehicle | recovered after s | min separation m "
             "| ring p95 m (last 15 s) | farthest off (mean m) | progress spread m | states |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for w in r["rows"]:
        rec = "never" if w["recovered_s"] is None else f"{w['recovered_s']:.1f}"
        veh = "halves" if w["vehicle"] is None else w["vehicle"]
        lines.append(f"| {w['minute']} | {w['fault']} | {veh} | {rec} "
                     f"| {f(w['min_separation_m'])} | {f(w['ring_p95_m'])} "
                     f"| {w['worst']} ({f(w['worst_m'])}) | {f(w['s_spread_m'])} "
                     f"| {', '.join(w['states'])} |")  # fmt: skip
    lines += ["", "| process | RSS MB first → last | fds first → last | CPU % (mean) |",
              "|---|---|---|---|"]  # fmt: skip
    for name, xs in sorted(r["samples"].items()):
        share = soak_rules.cpu_percent(xs)
        cpu = f"{share:.1f}" if math.isfinite(share) else "-"
        lines.append(f"| {name} | {xs[0][1]:.0f} → {xs[-1][1]:.0f} | {xs[0][2]} → {xs[-1][2]} "
                     f"| {cpu} |")  # fmt: skip
    return "\n".join(lines)


def main(minutes: float, vehicles: int, out: str | None, config: str, prefix: str,
         faults: str, delay: float = 0.0) -> int:  # fmt: skip
    """``soak --bed``: needs root; exit 0 on PASS, 1 on FAIL, 2 when it cannot run."""
    if os.geteuid() != 0:
        print("soak --bed: needs root (network namespaces)", file=sys.stderr)
        return 2
    kinds = tuple(k for k in faults.split(",") if k)
    folder = FsPath(out or "out/bench/soak_bed")
    ensure_token_file(folder / TOKEN_NAME)
    cfg = long_fleet(load_model(config, FleetRunConfig), minutes, vehicles, folder / TOKEN_NAME)
    r = soak_bed(cfg, int(minutes), folder, prefix, kinds, delay)
    print(table(r))
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"namespaces left: {r['left'] or 'none'}")
    print("PASS" if not r["failed"] else "FAIL: " + "; ".join(r["failed"]))
    (folder / "soak_bed.json").write_text(json.dumps(r, indent=2, default=str))
    (folder / "soak_bed.md").write_text(table(r) + "\n")
    return 0 if not r["failed"] else 1
