"""Does every Zenoh link come back after a partition heals? Bare sessions on the test bed.

One bare session per vehicle host (:mod:`swarm_tools.bench.zenoh_heal_node`: the companion's
own ``zenoh_config``, mutual TLS, vehicle i dials every j < i as the fleet does), every one
publishing its state at 20 Hz and hearing all. Per gossip setting and cut length: the mesh is
formed, then each cycle waits 1-3 s (seeded), cuts the hosts into two halves for the cut
length (+0-0.5 s, seeded), heals, and watches for ``--window`` s which ordered pairs hear
each other again and when. A pair not heard again in the window is a split; its state (who
hears whom, whose token each holds, which transports are open) is recorded and the sessions
are restarted for the next cycle. Root (namespaces); hold both locks:

    flock /tmp/bench.lock flock /tmp/integration.lock nice -n 19 \\
        python -m swarm_tools.bench.zenoh_heal [--hosts 6] [--cuts 3,10,20] [--cycles 5] \\
        [--settings on,off,routers] [--seed 1] [--out out/bench]

Writes ``zenoh_heal.json`` (every cycle) and ``zenoh_heal.md`` (the table) in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import random
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

from swarm_tools.bench import heal_rules as rules
from swarm_tools.bench.zenoh_heal_node import SWARM
from swarm_tools.keys import ensure_keys
from swarm_tools.netbed import impair
from swarm_tools.netbed.bed import Bed
from swarm_tools.netbed.ip import in_netns, run
from swarm_tools.netbed.plan import Plan, make_plan

BASE_PORT = 23000  # the brief's range: 23000-23499 (peer i listens on BASE_PORT + 1 + i)
MESH_TIMEOUT_S = 30.0
POLL_S = 0.1


class Node:
    """One node process on its host; its newest report kept by a reader thread."""

    def __init__(self, cmd: list[str], log: IO[str]) -> None:
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, text=True
        )
        self.lock = threading.Lock()
        self.report: dict[str, Any] = {}
        self.zid = ""
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                rep = json.loads(line)
            except ValueError:
                continue
            with self.lock:
                self.report = rep
                self.zid = rep.get("zid", self.zid)

    def latest(self) -> dict[str, Any]:
        with self.lock:
            return self.report

    def stop(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


class Swarm:
    """The ``n`` node processes of one gossip setting."""

    def __init__(self, plan: Plan, n: int, gossip: str, keys: str, logs: Path) -> None:
        self.plan, self.n = plan, n
        self.nodes: dict[int, Node] = {}
        for i in range(n):
            ep = [self.endpoint(j) for j in range(n)]
            args = ["--vehicle", str(i), "--vehicles", str(n), "--keys", keys,
                    "--gossip", gossip, "--listen", ep[i], "--connect", *ep[:i]]  # fmt: skip
            cmd = in_netns(plan.vehicle(i).netns, [sys.executable, "-m",
                           "swarm_tools.bench.zenoh_heal_node", *args])  # fmt: skip
            log = (logs / f"node{i}.log").open("a")
            self.nodes[i] = Node(cmd, log)

    def endpoint(self, i: int) -> str:
        return f"tcp/{self.plan.vehicle(i).address}:{BASE_PORT + 1 + i}"

    def reports(self) -> dict[int, dict[str, Any]]:
        return {i: node.latest() for i, node in self.nodes.items()}

    def zids(self) -> dict[int, str]:
        return {i: node.zid for i, node in self.nodes.items()}

    def meshed(self, timeout: float) -> bool:
        end = time.time() + timeout
        while time.time() < end:
            reps, now = self.reports(), time.time()
            if all(rules.flowing(reps[i], j, now) for i, j in rules.all_pairs(self.n)):
                return True
            time.sleep(POLL_S)
        return False

    def dialed(self) -> set[rules.Pair]:
        """Every open link between the hosts, by who opened it (``ss`` in each namespace)."""
        address_of = {self.plan.vehicle(i).address: i for i in range(self.n)}
        out: set[rules.Pair] = set()
        for i in range(self.n):
            h = self.plan.vehicle(i)
            ss = run(in_netns(h.netns, ["ss", "-Htn", "state", "established"]), check=False)
            out |= rules.dials(ss, h.address, BASE_PORT + 1 + i, address_of)
        return out

    def stop(self) -> None:
        for node in self.nodes.values():
            node.stop()


def cut(plan: Plan, n: int) -> None:
    a, b = rules.halves(n)
    for side, other in ((a, b), (b, a)):
        far = [plan.vehicle(j).address for j in other]
        for i in side:
            impair.partition(plan.vehicle(i).netns, far)


def heal(plan: Plan, n: int) -> None:
    for i in range(n):
        impair.clear(plan.vehicle(i).netns, impair.PARTITION_PRIO)


def one_cycle(
    swarm: Swarm, setting: str, cut_s: float, k: int, rng: random.Random, window: float
) -> rules.Cycle:
    time.sleep(rng.uniform(1.0, 3.0))
    cut(swarm.plan, swarm.n)
    time.sleep(cut_s + rng.uniform(0.0, 0.5))
    healed = time.time()  # before the filters go: a pair whose two hosts are cleared first
    heal(swarm.plan, swarm.n)  # may hear each other before the last host is
    pairs = rules.cross_pairs(swarm.n)
    back: dict[rules.Pair, float | None] = dict.fromkeys(pairs)
    while time.time() < healed + window:
        reps = swarm.reports()
        for i, j in pairs:
            if back[(i, j)] is None:
                back[(i, j)] = rules.resumed_after(reps[i], j, healed)
        if all(v is not None for v in back.values()):
            break
        time.sleep(POLL_S)
    reps, now, zids = swarm.reports(), time.time(), swarm.zids()
    detail = [rules.describe(p, reps, zids, now) for p, v in back.items() if v is None]
    return rules.Cycle(setting, cut_s, k, back, detail, swarm.dialed())


def run_setting(
    plan: Plan, args: argparse.Namespace, setting: str, cut_s: float, keys: str, logs: Path,
    say: Any,
) -> list[rules.Cycle]:  # fmt: skip
    rng = random.Random(f"{args.seed}-{setting}-{cut_s}")
    out: list[rules.Cycle] = []
    swarm = Swarm(plan, args.hosts, setting, keys, logs)
    try:
        for k in range(args.cycles):
            if not swarm.meshed(MESH_TIMEOUT_S):
                say(f"{setting} cut {cut_s:g}: no full mesh in {MESH_TIMEOUT_S:g} s, restarting")
                swarm.stop()
                swarm = Swarm(plan, args.hosts, setting, keys, logs)
                continue
            c = one_cycle(swarm, setting, cut_s, k, rng, args.window)
            out.append(c)
            worst = max((v for v in c.recovery.values() if v is not None), default=None)
            say(f"{setting} cut {cut_s:g} cycle {k}: split={c.split} worst={worst} "
                f"{json.dumps(c.detail)}")  # fmt: skip
            if c.split:  # a fresh swarm for the next cycle
                swarm.stop()
                swarm = Swarm(plan, args.hosts, setting, keys, logs)
    finally:
        swarm.stop()
    return out


def loopback_dials(settings: list[str], n: int, keys: str, logs: Path) -> dict[str, Any]:
    """Per setting: the links ``n`` node processes on loopback (no bed, no root) opened, by
    who opened them (``ss -p``: a socket of node i not on i's listening port is i's dial)."""
    out: dict[str, Any] = {}
    for setting in settings:
        eps = [f"tcp/127.0.0.1:{BASE_PORT + 400 + i}" for i in range(n)]
        nodes = []
        for i in range(n):
            args = ["--vehicle", str(i), "--vehicles", str(n), "--keys", keys, "--gossip",
                    setting, "--listen", eps[i], "--connect", *eps[:i]]  # fmt: skip
            cmd = [sys.executable, "-m", "swarm_tools.bench.zenoh_heal_node", *args]
            nodes.append(Node(cmd, (logs / f"loopback{i}.log").open("a")))
        end = time.time() + MESH_TIMEOUT_S  # every pair heard, then gossip's dials settle
        while time.time() < end and not all(
            rules.flowing(nodes[i].latest(), j, time.time()) for i, j in rules.all_pairs(n)
        ):
            time.sleep(POLL_S)
        time.sleep(3.0)
        ss = run(["ss", "-Htnp", "state", "established"], check=False)
        pid_of = {node.proc.pid: i for i, node in enumerate(nodes)}
        port_of = {BASE_PORT + 400 + i: i for i in range(n)}
        dialed = rules.loopback_dials(ss, pid_of, port_of)
        for node in nodes:
            node.stop()
        out[setting] = {"dialed": [f"{i}->{j}" for i, j in sorted(dialed)],
                        "mutual": [f"{i}<->{j}" for i, j in rules.mutual(dialed)]}  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hosts", type=int, default=6)
    p.add_argument("--cuts", default="3,10,20", help="cut lengths, s (comma-separated)")
    p.add_argument("--cycles", type=int, default=5, help="cuts per setting and length")
    p.add_argument("--settings", default="on,off,routers", help="zenoh.gossip values")
    p.add_argument("--window", type=float, default=15.0, help="s after the heal to wait")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--prefix", default="swg")
    p.add_argument("--out", default="out/bench")
    p.add_argument(
        "--loopback-dials",
        action="store_true",
        help="only count who dials whom, on loopback (no bed, no root)",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    logs = out / "zenoh_heal_logs"
    logs.mkdir(parents=True, exist_ok=True)
    if args.loopback_dials:
        lkeys = str((out / "zenoh_heal_keys_lo").resolve())
        ensure_keys(lkeys, SWARM, list(range(args.hosts)), [], [], ["127.0.0.1"])
        found = loopback_dials(args.settings.split(","), args.hosts, lkeys, logs)
        (out / "zenoh_heal_dials.json").write_text(json.dumps(found, indent=2))
        print(json.dumps(found, indent=2))
        return 0
    plan = make_plan(args.hosts, 0, args.prefix)
    keys = str((out / "zenoh_heal_keys").resolve())
    ensure_keys(keys, SWARM, list(range(args.hosts)), [], [],
                [plan.vehicle(i).address for i in range(args.hosts)])  # fmt: skip

    def say(line: str) -> None:
        print(time.strftime("%H:%M:%S"), line, flush=True)

    cycles: list[rules.Cycle] = []
    table = ""
    started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    with Bed(plan):
        for i in range(args.hosts):
            impair.prepare(plan.vehicle(i).netns)
        for cut_s in [float(c) for c in args.cuts.split(",")]:
            for setting in args.settings.split(","):  # settings side by side per cut
                cycles += run_setting(plan, args, setting, cut_s, keys, logs, say)
                table = write(out, started, args, cycles)  # so far, if the run is stopped
    print(table)
    return 0


def write(out: Path, started: str, args: argparse.Namespace, cycles: list[rules.Cycle]) -> str:
    """``zenoh_heal.json`` and ``zenoh_heal.md`` of the cycles so far; the table."""
    rows = rules.summary(cycles)
    record = {"started": started, "args": vars(args), "summary": rows,
              "cycles": [c.to_json() for c in cycles]}  # fmt: skip
    (out / "zenoh_heal.json").write_text(json.dumps(record, indent=2))
    table = rules.markdown(rows)
    (out / "zenoh_heal.md").write_text(table)
    return table


if __name__ == "__main__":
    sys.exit(main())
