"""Bounded work under flood: a simulated fleet keeps its loop rate while a stranger floods.

    python -m swarm_tools.bench.flood [--vehicles 3] [--payloads 100000] [--rate 20000]
                                      [--security plain tls] [--out out/bench] [--check]

A simulator process flies ``--vehicles`` PX4s, one companion process each (meshed over Zenoh
on loopback, auto start); once all fly the formation, a flooder process puts ``--payloads``
malformed payloads at ``--rate`` per second on every key a companion reads:

* ``state/<id>`` (real and unknown ids): random bytes, 2 KiB, NaN positions, a wrong id in
  the payload, and keys that carry no id (``state/abc``, ``state/007``);
* ``cmd`` and ``cmd/<id>``: bad JSON, and well-formed commands that expired an hour ago;
* ``alive/<id>``: liveliness tokens of unknown ids declared (600, more than a bus tracks),
  then undeclared and declared again (churn).

With ``plain`` security the flood reaches every decoder; with ``tls`` the flooder is a
stranger holding a certificate from another CA, and the report says whether it connected.
Each companion's tick log (``t``, ``dur_ms``) gives, over the flood: the tick rate, p50/p99/max
tick duration, ticks longer than two periods and gaps between ticks longer than two periods;
the statuses give the reject counters the flood added. With ``--check`` it exits 1 unless
every companion ticked at >= 19 Hz with no tick (duration or gap) over two periods.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

SWARM = "flood"
RATE_HZ = 20.0
FAKE_IDS = range(1000, 1064)  # unknown vehicles whose states are malformed
TOKEN_IDS = range(2000, 2600)  # unknown vehicles' liveliness tokens: more than a bus tracks
COMPANION = """swarm: {swarm}
auto_start: true
formation_altitude: {altitude}
law: {{radius: 10, comm_range: 200, v_max: 4, a_max: 3, safety_distance: 2}}
mission:
  path: {{kind: line, start: [0, 0], end: [400, 0], spacing: 10}}
  transit_speed: 0.5
safety: {{max_speed_xy: 5, safety_distance: 2}}
zenoh: {{security: {{mode: plain}}}}
"""


@dataclass(frozen=True)
class Ports:
    """MAVLink: simulator binds ``api_local+i`` (and ``gcs_local+i``, sending to
    ``gcs_remote``), companion ``api_remote+i``; Zenoh ``zenoh+i``."""

    api_local: int = 36610
    api_remote: int = 36640
    zenoh: int = 48200
    gcs_local: int | None = None  # None: no GCS link
    gcs_remote: int = 14550
    control: int | None = None  # the simulator's fault-injection port


# ----------------------------------------------------------------------------- payloads
def malformed(swarm: str, real: list[int], wall: float) -> list[tuple[str, str, bytes]]:
    """(label, key, payload) of every malformed kind the flooder cycles through."""
    from companion.bus import codec
    from companion.bus.vocabulary import SwarmKeys, encode_command
    from companion.mission.states import Command

    keys = SwarmKeys(swarm)
    rng = random.Random(1)
    out: list[tuple[str, str, bytes]] = []

    def state(vehicle: int, pos: tuple[float, float, float]) -> bytes:
        return codec.encode(
            codec.StateMsg(vehicle, 7, 1, 0.0, pos, (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, 0)
        )

    for vid in [*real, *FAKE_IDS]:
        k = keys.state(vid)
        out.append(("state_garbage", k, rng.randbytes(rng.randrange(1, 80))))
        out.append(("state_oversize", k, rng.randbytes(2048)))
        out.append(("state_nan", k, state(vid, (math.nan, 0.0, -8.0))))
        out.append(("state_wrong_id", k, state(vid + 1, (0.0, 0.0, -8.0))))
    for tail in ("abc", "007", "-1", "70000"):
        out.append(("state_bad_key", f"{keys.prefix}/state/{tail}", state(1, (0.0, 0.0, -8.0))))
    for vid in real:  # a valid state of the right id with bytes overwritten
        buf = bytearray(state(vid, (5.0, 5.0, -8.0)))
        for _ in range(8):
            buf[rng.randrange(len(buf))] = rng.randrange(256)
            out.append(("state_mutated", keys.state(vid), bytes(buf)))
    for vid in [None, *real]:
        k = keys.cmd(vid)
        for n in range(8):
            out.append(("cmd_bad_json", k, b'{"cmd": "hold", "id": ' + bytes([0xFF - n])))
            expired = encode_command(Command.HOLD, f"flood-{vid}-{n}", wall - 3600.0)
            out.append(("cmd_expired", k, expired))
            out.append(("cmd_garbage", k, rng.randbytes(rng.randrange(1, 1200))))
    rng.shuffle(out)
    return out


def flood(session: Any, swarm: str, real: list[int], payloads: int, rate: float) -> dict[str, Any]:
    """Put ``payloads`` payloads at ``rate``/s, one in 20 a liveliness token declared or
    undeclared; the monotonic start and end, and what was sent per kind."""
    import zenoh

    from companion.bus.vocabulary import SwarmKeys

    keys = SwarmKeys(swarm)
    kinds = malformed(swarm, real, time.time())
    pubs = {
        k: session.declare_publisher(k, congestion_control=zenoh.CongestionControl.DROP)
        for k in {key for _, key, _ in kinds}
    }
    tokens: list[Any] = []
    declared = 0
    sent: Counter[str] = Counter()
    batch = max(1, int(rate / 200))  # every 5 ms
    t0 = time.monotonic()
    for i in range(payloads):
        if i % 20 == 19:  # declare until TOKEN_IDS are all held, then undeclare and redeclare
            if len(tokens) >= len(TOKEN_IDS):
                tokens.pop(0).undeclare()
            else:
                vid = TOKEN_IDS[declared % len(TOKEN_IDS)]  # the one undeclared last, if any
                tokens.append(session.liveliness().declare_token(keys.alive(vid)))
                declared += 1
            sent["alive_churn"] += 1
        else:
            label, key, payload = kinds[i % len(kinds)]
            pubs[key].put(payload)
            sent[label] += 1
        if i % batch == batch - 1:
            lag = t0 + (i + 1) / rate - time.monotonic()
            if lag > 0:
                time.sleep(lag)
    t1 = time.monotonic()
    for tok in tokens:
        tok.undeclare()
    for pub in pubs.values():
        pub.undeclare()
    return {"t0": t0, "t1": t1, "sent": dict(sent), "achieved_rate": payloads / (t1 - t0)}


def flooder_main(endpoints: list[str], real: list[int], payloads: int, rate: float,
                 foreign_keys: str | None) -> dict[str, Any]:  # fmt: skip
    """The flooder process: plain Zenoh, or (``foreign_keys``) mutual TLS with a
    certificate named ``vehicle1`` from a CA that is not the swarm's."""
    import zenoh

    from companion.bus.security import ZenohSecurity
    from companion.bus.zenoh_bus import zenoh_config
    from companion.config import ZenohConfig

    if foreign_keys is None:
        sec = ZenohSecurity(mode="plain")
    else:
        sec = ZenohSecurity(mode="tls", keys=foreign_keys, roster=real)
    report: dict[str, Any] = {"stranger": "plain" if foreign_keys is None else "foreign-ca"}
    client = ZenohConfig(mode="client", connect=endpoints[:1], security=sec)
    try:
        zenoh.open(zenoh_config(client, "vehicle1", SWARM)).close()
        report["client_connected"] = True
    except zenoh.ZError as err:
        report["client_connected"] = False
        report["client_error"] = str(err).splitlines()[0][:160]
    # As a peer the session opens (it keeps dialling): flood whatever it reaches.
    peer = ZenohConfig(connect=endpoints, security=sec)
    session = zenoh.open(zenoh_config(peer, "vehicle1", SWARM))
    time.sleep(1.0)  # let the links come up (if they can)
    try:
        report |= flood(session, SWARM, real, payloads, rate)
    finally:
        session.close()
    return report


# ---------------------------------------------------------------------------- analysis
@dataclass
class TickStats:
    """One companion's ticks during the flood."""

    ticks: int
    hz: float
    p50_ms: float
    p99_ms: float
    max_ms: float
    long_ticks: int  # ticks whose own duration exceeded two periods
    late_gaps: int  # starts of consecutive ticks further apart than two periods
    max_gap_ms: float
    neighbours_median: float = math.nan  # neighbours the law used per tick (n-1 when all heard)
    rejects: dict[str, int] = field(default_factory=dict)


def tick_stats(records: list[dict[str, Any]], t0: float, t1: float,
               rate_hz: float = RATE_HZ) -> TickStats:  # fmt: skip
    """Statistics of the ticks that started in [t0, t1] (monotonic seconds)."""
    import numpy as np

    inside = [r for r in records if t0 <= r["t"] <= t1]
    if not inside:
        return TickStats(0, 0.0, math.nan, math.nan, math.nan, 0, 0, math.inf)
    dur = np.array([r["dur_ms"] for r in inside])
    two = 2000.0 / rate_hz
    times = np.array([t0, *(r["t"] for r in inside), t1])  # gaps at the edges count too
    gaps = np.diff(times) * 1000.0
    return TickStats(
        ticks=len(inside), hz=len(inside) / (t1 - t0),
        p50_ms=float(np.percentile(dur, 50)), p99_ms=float(np.percentile(dur, 99)),
        max_ms=float(dur.max()), long_ticks=int((dur > two).sum()),
        late_gaps=int((gaps > two).sum()), max_gap_ms=float(gaps.max()),
        neighbours_median=float(np.median([len(r["neighbours"]) for r in inside])),
    )  # fmt: skip


def read_ticks(path: Path) -> list[dict[str, Any]]:
    """Complete lines of a (live) tick log."""
    text = path.read_text() if path.exists() else ""
    return [json.loads(x) for x in text[: text.rfind("\n") + 1].splitlines()]


def _state(path: Path) -> str:
    ticks = read_ticks(path)
    return str(ticks[-1]["state"]) if ticks else "none"


class Statuses:
    """The newest status of every companion, heard by an observer session."""

    def __init__(self, endpoints: list[str], n: int, keys: str | None) -> None:
        import zenoh

        from companion.bus.security import ZenohSecurity
        from companion.bus.vocabulary import SwarmKeys
        from companion.bus.zenoh_bus import zenoh_config
        from companion.config import ZenohConfig

        if keys is None:
            sec = ZenohSecurity(mode="plain")
        else:
            sec = ZenohSecurity(mode="tls", keys=keys, roster=list(range(n)))
        cfg = ZenohConfig(connect=endpoints, security=sec)
        self._lock = threading.Lock()
        self.newest: dict[int, Any] = {}
        self.session = zenoh.open(zenoh_config(cfg, "operator", SWARM))
        self._sub = self.session.declare_subscriber(
            SwarmKeys(SWARM).every("status"), self._on_status
        )

    def _on_status(self, sample: Any) -> None:
        from companion.bus.vocabulary import FormatError, Status

        with contextlib.suppress(FormatError):
            status = Status.from_json(sample.payload.to_bytes())
            with self._lock:
                self.newest[status.vehicle] = status

    def rejects(self) -> dict[int, dict[str, int]]:
        with self._lock:
            return {v: dict(s.rejects) for v, s in self.newest.items()}

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


# ------------------------------------------------------------------------------ a run
@contextlib.contextmanager
def fleet(n: int, ports: Ports, tmp: Path, secure: bool, altitude: float = 8.0,
          mavlink_keys: str | None = None,
          procs: list[subprocess.Popen[bytes]] | None = None, companion: str = COMPANION,
          ) -> Iterator[tuple[list[Path], str | None]]:  # fmt: skip
    """A simulator and ``n`` companion processes (stopped on exit): their tick logs, and the
    keys directory with ``secure``. ``companion``: the companions' config (a template of
    ``swarm`` and ``altitude``); ``mavlink_keys``: a folder where each vehicle's MAVLink
    signing key is made and used by both ends; ``procs``: filled with the processes
    (simulator first)."""
    from sim_bridge.control import TOKEN_NAME, ensure_token_file
    from swarm_common.identities import mavlink_key_path
    from swarm_tools.keys import create_mavlink_key, ensure_keys

    tmp.mkdir(parents=True, exist_ok=True)
    gcs = "null" if ports.gcs_local is None else str(ports.gcs_local)
    signing = ""
    companion = companion.format(swarm=SWARM, altitude=altitude)
    control = ""
    if ports.control is not None:  # its secret in tmp/control.token (sim_bridge.control)
        ensure_token_file(tmp / TOKEN_NAME)
        control = f"control_port: {ports.control}\ncontrol_token: '{tmp / TOKEN_NAME}'\n"
    if mavlink_keys is not None:
        for i in range(n):
            if not mavlink_key_path(mavlink_keys, i).exists():
                create_mavlink_key(mavlink_keys, i)
        pattern = str(mavlink_key_path(mavlink_keys, 0)).replace("0.mavlink", "{id}.mavlink")
        signing = f"signing: {{key: '{pattern}'}}\n"
        companion += f"autopilot: {{signing_key: '{pattern}'}}\n"
    (tmp / "fleet.yaml").write_text(
        f"vehicles: {n}\npersona: px4\nready_after: 1\nhomes: {{layout: grid, spacing: 6}}\n"
        f"ports: {{api_local: {ports.api_local}, api_remote: {ports.api_remote}, "
        f"gcs_local: {gcs}, gcs_remote: {ports.gcs_remote}}}\n{signing}{control}"
    )
    (tmp / "companion.yaml").write_text(companion)
    keys = None
    if secure:
        keys = str(tmp / "keys")
        ensure_keys(keys, SWARM, list(range(n)), ["operator"])
    py = [sys.executable, "-m", "swarm_tools.cli"]
    procs = [] if procs is None else procs
    logs = [tmp / f"tick{i}.jsonl" for i in range(n)]
    with contextlib.ExitStack() as files:
        try:
            err = files.enter_context(open(tmp / "sim.log", "wb"))
            sim = [*py, "sim", "--config", str(tmp / "fleet.yaml")]
            procs.append(subprocess.Popen(sim, stdout=err, stderr=err))
            for i in range(n):
                args = [*py, "companion", "--config", str(tmp / "companion.yaml"),
                        "--vehicle-id", str(i), "--mavlink",
                        f"udpin:127.0.0.1:{ports.api_remote + i}",
                        "--zenoh-listen", f"tcp/127.0.0.1:{ports.zenoh + i}",
                        "--tick-log", str(logs[i])]  # fmt: skip
                for j in range(n):
                    if j != i:
                        args += ["--zenoh-connect", f"tcp/127.0.0.1:{ports.zenoh + j}"]
                if keys is not None:
                    args += ["--keys", keys, "--vehicles", str(n)]
                err = files.enter_context(open(tmp / f"c{i}.log", "wb"))
                procs.append(subprocess.Popen(args, stdout=err, stderr=err))
            yield logs, keys
        finally:
            for p in reversed(procs):
                if p.poll() is None:
                    p.terminate()
            for p in procs:
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)


def run(security: str, n: int, payloads: int, rate: float, ports: Ports, tmp: Path,
        ready: tuple[str, ...] = ("form", "transit"), altitude: float = 8.0,
        timeout: float = 120.0) -> dict[str, Any]:  # fmt: skip
    """One flood against a fleet: the flooder's report and every companion's TickStats."""
    secure = security == "tls"
    endpoints = [f"tcp/127.0.0.1:{ports.zenoh + i}" for i in range(n)]
    with fleet(n, ports, tmp, secure, altitude) as (logs, keys):
        deadline = time.monotonic() + timeout
        while not all(_state(p) in ready for p in logs):
            if time.monotonic() > deadline:
                raise RuntimeError(f"fleet not ready: {[_state(p) for p in logs]}")
            time.sleep(0.5)
        statuses = Statuses(endpoints, n, keys)
        try:
            time.sleep(1.5)  # a status from each (2 Hz)
            before = statuses.rejects()
            foreign = None
            if secure:
                from swarm_tools.keys import ensure_keys

                foreign = str(tmp / "foreign")
                ensure_keys(foreign, SWARM, [1], [])
            spec = {"endpoints": endpoints, "real": list(range(n)), "payloads": payloads,
                    "rate": rate, "foreign": foreign}  # fmt: skip
            cmd = [sys.executable, "-m", "swarm_tools.bench.flood", "--flooder", json.dumps(spec)]
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
            if out.returncode != 0:
                raise RuntimeError(f"flooder failed: {out.stderr[-2000:]}")
            report: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
            time.sleep(1.5)
            after = statuses.rejects()
        finally:
            statuses.close()
        states = [_state(p) for p in logs]
        stats = []
        for i, p in enumerate(logs):
            st = tick_stats(read_ticks(p), report["t0"], report["t1"])
            b, a = before.get(i, {}), after.get(i, {})
            st.rejects = {k: v - b.get(k, 0) for k, v in sorted(a.items()) if v - b.get(k, 0)}
            stats.append(st)
    return {"security": security, "vehicles": n, "flooder": report, "states_after": states,
            "companions": [asdict(s) for s in stats]}  # fmt: skip


def table(result: dict[str, Any]) -> str:
    """Markdown rows: one per companion."""
    f = result["flooder"]
    lines = [
        f"{result['security']}: {sum(f['sent'].values())} payloads in {f['t1'] - f['t0']:.1f} s "
        f"({f['achieved_rate']:.0f}/s); stranger's client connected: {f['client_connected']}; "
        f"states after: {', '.join(result['states_after'])}",
        "",
        "| vehicle | ticks | Hz | p50 ms | p99 ms | max ms | ticks > 2 periods | gaps > 2 periods "
        "| max gap ms | neighbours used | rejects added |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, c in enumerate(result["companions"]):
        rej = ", ".join(f"{k.removeprefix('reject_')} {v}" for k, v in c["rejects"].items())
        lines.append(
            f"| {i} | {c['ticks']} | {c['hz']:.1f} | {c['p50_ms']:.1f} | {c['p99_ms']:.1f} | "
            f"{c['max_ms']:.1f} | {c['long_ticks']} | {c['late_gaps']} | {c['max_gap_ms']:.0f} "
            f"| {c['neighbours_median']:.0f} | {rej or 'none'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, default=3, choices=range(1, 11))
    p.add_argument("--payloads", type=int, default=100_000)
    p.add_argument("--rate", type=float, default=20_000.0, help="payloads per second")
    p.add_argument("--security", nargs="+", choices=["plain", "tls"], default=["plain", "tls"])
    p.add_argument("--out", help="folder for flood.json")
    p.add_argument("--check", action="store_true", help="exit 1 unless the strict numbers hold")
    p.add_argument("--flooder", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.flooder:
        a = json.loads(args.flooder)
        report = flooder_main(a["endpoints"], a["real"], a["payloads"], a["rate"], a["foreign"])
        print(json.dumps(report), flush=True)
        return 0
    results = []
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for k, security in enumerate(args.security):
            ports = Ports(36610 + 10 * k, 36640 + 10 * k, 48200 + 20 * k)
            result = run(security, args.vehicles, args.payloads, args.rate, ports,
                         Path(tmp) / security)  # fmt: skip
            print(table(result) + "\n", flush=True)
            results.append(result)
            ok &= all(
                c["hz"] >= 19.0 and c["long_ticks"] == c["late_gaps"] == 0
                for c in result["companions"]
            )
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("PASS: every companion >= 19 Hz, no tick > 2 periods" if ok else "FAIL")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "flood.json").write_text(json.dumps(results, indent=2))
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
