"""CPU of one companion at 20 Hz with 25 neighbours (issue 4 §8).

    python -m swarm_tools.bench.companion_cpu [--seconds 20] [--secure [--rounds 2]]
        [--baseline-src DIR ... [--rounds 2]] [--mavsdk] [--profile DIR]
        [--topology router [--rounds 2] [--router-port 47701]] [--spread] [--port-base P]
        [--sections DIR] [--position-hz 20 50 [--rounds 2]] [--publish-every 1 4 [--rounds 2]]
        [--neighbours 0 24 [--rounds 2]] [--rate-hz 20 10 5 [--rounds 2]]

A simulator process runs one PX4 vehicle; a feeder process publishes 24 more vehicles
(liveliness tokens and 20 Hz states on a ring of 25, one slot left for the real one); the
companion flies the real vehicle into that ring. Once it has formed, its CPU time is read
from /proc over ``--seconds`` and reported as a fraction of one core, with its loop overruns.

``--secure``: an A/B in one run, plain then secure, ``--rounds`` times (with
``--baseline-src``: every leg of that A/B secure instead). Both legs give each
fake vehicle its own Zenoh session (ids 1..24, so the companion has 24 links, as in a peer
mesh); the secure leg adds mutual TLS and access control (keys made by
:func:`swarm_tools.keys.ensure_keys`, the companion started with ``--keys DIR --vehicles 25``,
each fake vehicle with its own certificate) and MAVLink 2 signing of the autopilot link.

``--baseline-src DIR`` (repeatable): an A/B in one run, ``--rounds`` times: this tree's
companion, then the companion of the checkout at each DIR in turn (e.g. /work/main; the
simulator and the feeder stay this tree's). ``--mavsdk``: one more leg with the MAVSDK
driver; its CPU includes its mavsdk_server (every descendant process is counted, for every
leg). ``--topology router``: an A/B in one run, ``--rounds`` times: the peer mesh of
``--secure``'s plain leg (24 links to the companion), then the same 24 fake vehicles and the
companion all in client mode through one ``swarm router`` (one link each), plain.
``--profile DIR``: this
tree's companion also runs once under cProfile (its main thread's CPU time over the
measurement window, :mod:`swarm_tools.bench.profiled`), written to DIR/companion.prof. Every
leg reports its CPU by thread too (``threads_pct_core``). ``--spread``: the fake vehicles
publish at their own phases of the period (a real fleet) instead of in one burst;
``--port-base P``: the companion's MAVLink port (the simulator's P + 40, Zenoh P + 1).
``--sections DIR``: one more leg of this tree's companion with the CPU of its loop's
sections counted (:mod:`swarm_tools.bench.sections`), written to DIR/sections.json; with
``--baseline-src``, every A/B leg instead (DIR/MODE-ROUND.json). Every leg also reports its
early ticks and early publishes (from the tick log).
``--position-hz 20 50``: an A/B in one run, ``--rounds`` times: this tree's companion asking
for its position (GLOBAL_POSITION_INT) at each rate in turn (``autopilot.position_rate_hz``).
``--publish-every 1 4``: the same, the companion and every fake vehicle sending a state every
N-th period in turn (``publish_every``; the fake vehicles hover, so none is ever urgent).
``--neighbours 0 24``: the same with that many fake vehicles in turn (0: the daemon's floor,
flying alone); ``--rate-hz 20 10 5``: the companion's control rate in turn.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

N_FAKE = 24
RADIUS = 15.0
SWARM = "cpubench"
SWEEPS: dict[str, tuple[type, str]] = {  # a measure() setting swept by --setting-name
    "position_hz": (float, "this tree's companion asking for its position at each rate "
                           "(autopilot.position_rate_hz)"),
    "publish_every": (int, "the companion and the fake vehicles sending every N-th state "
                           "(publish_every)"),
    "neighbours": (int, "the companion with this many fake neighbours (0: alone: the "
                        "daemon's floor)"),
    "rate_hz": (float, "the companion's control rate (rate_hz; the fake vehicles' too)"),
}  # fmt: skip
PORT_BASE = 36540  # --port-base: the autopilot link, +40 the simulator's, +1 Zenoh (see _ports)
PROFILE = (
    os.environ.get("COMPANION_PROFILE", "").split() if os.environ.get("COMPANION_PROFILE") else []
)


def _ports(base: int) -> tuple[int, int, int]:
    """The companion's MAVLink port, the simulator's and the companion's Zenoh listen port
    for ``--port-base`` (the historical 36540, 36580, 47700 by default)."""
    if base == PORT_BASE:
        return 36540, 36580, 47700
    return base, base + 40, base + 1


def _feeder(
    endpoint: str, seconds: float, keys: str = "", per_vehicle: bool = False, client: bool = False,
    spread: bool = False, every: int = 1, n_fake: int = N_FAKE, period_s: float = 0.05,
) -> None:  # fmt: skip
    """Publish the fake vehicles: one operator session (ids 100..), or with ``per_vehicle``
    one session per fake vehicle (ids 1..24), with its own certificate when ``keys`` is set;
    ``client``: the sessions in client mode (``endpoint`` a router). All 24 states in one
    burst every 50 ms, or with ``spread`` each at its own phase of the period (as a real
    fleet's vehicles, which tick independently, publish); ``every``: each vehicle only every
    ``every``-th period (vehicle k in periods ≡ k mod ``every``), its sequence counting its
    sends; ``n_fake`` of them on the ring of ``n_fake`` + 1, one period every ``period_s``."""
    import zenoh

    from companion.bus import codec
    from companion.bus.security import ZenohSecurity
    from companion.bus.vocabulary import SwarmKeys
    from companion.bus.zenoh_bus import zenoh_config
    from companion.config import ZenohConfig
    from swarm_common.identities import vehicle_cn

    swarm_keys = SwarmKeys(SWARM)
    # formed, armed, offboard and flying the ring: members (without IN_RING, obstacles)
    ring_flags = codec.FORMED | codec.ARMED | codec.OFFBOARD | codec.IN_RING
    if keys:
        sec = ZenohSecurity(mode="tls", keys=keys, roster=list(range(n_fake + 1)))
    else:
        sec = ZenohSecurity(mode="plain")
    cfg = ZenohConfig(mode="client" if client else "peer", connect=[endpoint], security=sec)
    ids = [1 + k for k in range(n_fake)] if per_vehicle else [100 + k for k in range(n_fake)]
    if per_vehicle:
        sessions = [zenoh.open(zenoh_config(cfg, vehicle_cn(v), SWARM)) for v in ids]
    else:
        sessions = [zenoh.open(zenoh_config(cfg, "operator", SWARM))] * n_fake
    pairs = list(zip(sessions, ids, strict=True))
    tokens = [s.liveliness().declare_token(swarm_keys.alive(v)) for s, v in pairs]
    pubs = [s.declare_publisher(swarm_keys.state(v)) for s, v in pairs]
    start = time.monotonic()
    period = 0
    seqs = [0] * n_fake
    while time.monotonic() - start < seconds:
        period += 1
        for k, pub in enumerate(pubs):
            if period % every != k % every:
                continue
            if spread:  # vehicle k publishes at k/24 of the period
                time.sleep(max(0.0, start + period_s * (period + k / n_fake) - time.monotonic()))
            a = 2 * math.pi * (k + 1) / (n_fake + 1)
            pos = (RADIUS * math.cos(a), RADIUS * math.sin(a), -8.0)
            seqs[k] += 1
            msg = codec.StateMsg(ids[k], 1, seqs[k], time.monotonic(), pos, (0.0, 0.0, 0.0),
                                 0.0, 0.0, 0, 0, ring_flags)  # fmt: skip
            pub.put(codec.encode(msg))
        if not spread or not pubs:
            time.sleep(period_s)
    for t in tokens:
        t.undeclare()
    for p in pubs:
        p.undeclare()
    for s in dict.fromkeys(sessions):
        s.close()


def _descendants(pid: int) -> list[int]:
    """``pid`` and every process below it (a driver's server process)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        for task in Path(f"/proc/{p}/task").glob("*/children"):
            try:
                todo += [int(c) for c in task.read_text().split()]
            except OSError:
                continue
    return out


def _cpu_seconds(pid: int) -> float:
    """CPU time of ``pid`` and its live descendants."""
    total = 0
    for p in _descendants(pid):
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def _threads(pid: int) -> dict[str, float]:
    """CPU seconds of ``pid``'s threads (and its descendants'), by kind: ``main`` (the
    daemon's loop), ``python`` (its other Python threads: Zenoh's callback thread), Zenoh's
    runtime threads by name without their number (``rx``, ``tx``, ``net``, ``acc``, ``app``),
    and a child process by its command name."""
    out: dict[str, float] = {}
    tck = os.sysconf("SC_CLK_TCK")
    for p in _descendants(pid):
        for task in Path(f"/proc/{p}").glob("task/*"):
            try:
                head, tail = task.joinpath("stat").read_text().rsplit(")", 1)
            except OSError:
                continue
            fields = tail.split()
            comm = head.split("(", 1)[1]
            if p != pid:
                kind = f"child:{comm}"
            elif task.name == str(pid):
                kind = "main"
            else:
                kind = comm.rstrip("0123456789").rstrip("-") or comm
            out[kind] = out.get(kind, 0.0) + (int(fields[11]) + int(fields[12])) / tck
    return out


def _wait_for_port(port: int, timeout: float) -> None:
    """Until something accepts TCP connections on 127.0.0.1:``port`` (or ``timeout``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return
        except OSError:
            time.sleep(0.2)


def _state(tick_log: Path) -> str:
    text = tick_log.read_text() if tick_log.exists() else ""
    lines = text[: text.rfind("\n") + 1].splitlines()
    return json.loads(lines[-1])["state"] if lines else "none"


def _percentile(values: list[float], q: float) -> float:
    return sorted(values)[min(len(values) - 1, int(q * len(values)))] if values else math.nan


def measure(
    seconds: float,
    mode: str = "default",
    keys: str = "",
    src: str | None = None,
    driver: str = "pymavlink",
    profile: Path | None = None,
    router_port: int = 0,
    port_base: int = PORT_BASE,
    spread: bool = False,
    sections: Path | None = None,
    position_hz: float | None = None,
    publish_every: int = 1,
    label: str | None = None,
    neighbours: int = N_FAKE,
    rate_hz: float = 20.0,
) -> dict[str, Any]:
    """One companion's CPU over ``seconds`` once formed. ``mode``: ``default`` (one feeder
    session, plain: the historical setup), ``plain`` or ``secure`` (a session per fake
    vehicle; secure: mutual TLS, access control and MAVLink signing with ``keys``), or any
    other label (the default setup). ``router_port``: the companion and the fake vehicles
    (a session each) in client mode through a ``swarm router`` on that port. ``src``: run
    the companion of that checkout; ``driver``: the autopilot driver; ``profile``: write a
    cProfile of the companion there; ``port_base``: the ports used (:func:`_ports`);
    ``spread``: the fake vehicles publish at their own phases (see :func:`_feeder`);
    ``sections``: write the CPU of the loop's sections there (:mod:`.sections`);
    ``position_hz``: the companion asks for its position at this rate
    (``autopilot.position_rate_hz``; None: the default, unwritten); ``publish_every``: the
    companion and the fake vehicles send a state every N-th period; ``neighbours``: how many fake
    vehicles (0: the companion alone); ``rate_hz``: the companion's control rate (``rate_hz``)
    and the fake vehicles' period; ``label``: the leg's name in the result (default ``mode``)."""
    mav_port, sim_port, zenoh_port = _ports(port_base)
    tmp = Path(tempfile.mkdtemp())
    secure = mode == "secure"
    signing = f'signing: {{key: "{keys}/vehicle{{id}}.mavlink.key"}}\n' if secure else ""
    (tmp / "fleet.yaml").write_text(
        "vehicles: 1\npersona: px4\nready_after: 1\n"
        f"ports: {{api_local: {sim_port}, api_remote: {mav_port}, gcs_local: null}}\n" + signing
    )
    wanted = [f'signing_key: "{keys}/vehicle0.mavlink.key"'] if secure else []
    zen = "" if secure else "zenoh: {security: {mode: plain}}\n"  # secure: from --keys
    router = f"tcp/127.0.0.1:{router_port}"
    if router_port:
        zen = f"zenoh: {{mode: client, connect: [{router}], security: {{mode: plain}}}}\n"
    if driver != "pymavlink":
        wanted = [f"driver: {driver}"]
    if position_hz is not None:
        wanted.append(f"position_rate_hz: {position_hz:g}")
    autopilot = f"autopilot: {{{', '.join(wanted)}}}\n" if wanted else ""
    (tmp / "companion.yaml").write_text(
        f"swarm: {SWARM}\nauto_start: true\nformation_altitude: 8\n"
        f"law: {{radius: {RADIUS}, comm_range: 200, v_max: 4, a_max: 3, safety_distance: 1}}\n"
        "mission: {path: {kind: line, start: [0, 0], end: [1000, 0], spacing: 10},"
        " transit_speed: 0.5}\n"
        "safety: {safety_distance: 1}\n" + zen + autopilot + f"publish_every: {publish_every}\n"
        f"rate_hz: {rate_hz:g}\n"
    )
    py = sys.executable
    procs = [
        subprocess.Popen(
            [py, "-m", "swarm_tools.cli", "sim", "--config", str(tmp / "fleet.yaml")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    if router_port:
        procs.append(
            subprocess.Popen(
                [
                    py,
                    "-m",
                    "swarm_tools.cli",
                    "router",
                    "--listen",
                    router,
                    "--insecure",
                    "--swarm",
                    SWARM,
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        _wait_for_port(router_port, 30.0)
    tick_log = Path(os.environ.get("COMPANION_TICK_LOG", tmp / "tick.jsonl"))
    tick_log.unlink(missing_ok=True)
    extra = ["--keys", keys, "--vehicles", str(neighbours + 1)] if secure else []
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = src
    # The profile covers the measurement window only, in the main thread's CPU time.
    prof = ["-m", "swarm_tools.bench.profiled", str(profile)] if profile else PROFILE
    if sections:
        prof = ["-m", "swarm_tools.bench.sections", str(sections)]
    windowed = bool(profile or sections)  # told by signals where the window is
    zenoh_at = [] if router_port else ["--zenoh-listen", f"tcp/127.0.0.1:{zenoh_port}"]
    try:
        comp = subprocess.Popen(
            [py, *prof, "-m", "swarm_tools.cli", "companion", "--config",
             str(tmp / "companion.yaml"), "--vehicle-id", "0", "--mavlink",
             f"udpin:127.0.0.1:{mav_port}", *zenoh_at, "--tick-log", str(tick_log), *extra],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
            cwd=src)  # fmt: skip
        procs.append(comp)
        feeder_keys = keys if secure else ""
        per_vehicle = mode != "default"
        at = router if router_port else f"tcp/127.0.0.1:{zenoh_port}"
        feeder = subprocess.Popen(
            [
                py,
                "-c",
                f"from swarm_tools.bench.companion_cpu import _feeder; _feeder({at!r}, "
                f"{seconds + 90}, {feeder_keys!r}, {per_vehicle}, {bool(router_port)}, {spread}, "
                f"{publish_every}, {neighbours}, {1.0 / rate_hz})",
            ]
        )
        procs.append(feeder)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and _state(tick_log) not in ("form", "transit"):
            time.sleep(0.5)
        state = _state(tick_log)
        time.sleep(3.0)
        if windowed:
            comp.send_signal(signal.SIGUSR1)
        c0, t0, w0 = _cpu_seconds(comp.pid), _threads(comp.pid), time.monotonic()
        r0 = _cpu_seconds(procs[1].pid) if router_port else 0.0
        n0 = len(tick_log.read_text().splitlines())
        time.sleep(seconds)
        c1, t1, w1 = _cpu_seconds(comp.pid), _threads(comp.pid), time.monotonic()
        r1 = _cpu_seconds(procs[1].pid) if router_port else 0.0
        if windowed:
            comp.send_signal(signal.SIGUSR2)
            time.sleep(1.0)  # the profile is written
        lines = tick_log.read_text().splitlines()
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    recs = [json.loads(x) for x in lines[n0:-1]]
    used = [len(r["neighbours"]) for r in recs]
    early_publish = recs[-1].get("published_early", 0) - recs[0].get("published_early", 0)
    dur = [float(r.get("dur_ms", math.nan)) for r in recs]
    return {
        "mode": label or mode,
        "secure": secure,
        "src": src or ".",
        "position_hz": position_hz,
        "publish_every": publish_every,
        "neighbours": neighbours,
        "control_rate_hz": rate_hz,
        "driver": driver,
        "spread": spread,
        "state": state,
        "neighbours_median": sorted(used)[len(used) // 2] if used else 0,
        "ticks": len(lines) - n0,
        "rate_hz": (len(lines) - n0) / (w1 - w0),
        "tick_ms_p50": _percentile(dur, 0.5),
        "tick_ms_p90": _percentile(dur, 0.9),
        "early_ticks": sum(1 for r in recs if r.get("early")),
        "early_publishes": early_publish if recs else 0,
        "cpu_pct_core": 100 * (c1 - c0) / (w1 - w0),
        "router_cpu_pct_core": 100 * (r1 - r0) / (w1 - w0),
        "threads_pct_core": {
            k: round(100 * (v - t0.get(k, 0.0)) / (w1 - w0), 2) for k, v in sorted(t1.items())
        },
    }


def _print(r: dict[str, Any]) -> None:
    print(f"[{r['mode']}] companion state: {r['state']}", flush=True)
    print(
        f"[{r['mode']}] neighbours used per tick: median {r['neighbours_median']} "
        f"(of {r['neighbours']})"
    )
    print(f"[{r['mode']}] ticks: {r['ticks']} ({r['rate_hz']:.1f} Hz), tick duration p50 "
          f"{r['tick_ms_p50']:.2f} ms, p90 {r['tick_ms_p90']:.2f} ms")  # fmt: skip
    print(f"[{r['mode']}] early ticks {r['early_ticks']}, early publishes {r['early_publishes']}")
    print(f"[{r['mode']}] companion CPU: {r['cpu_pct_core']:.2f} % of one core", flush=True)
    if r.get("router_cpu_pct_core"):
        print(f"[{r['mode']}] router CPU: {r['router_cpu_pct_core']:.2f} % of one core")
    by = ", ".join(f"{k} {v:.2f}" for k, v in r["threads_pct_core"].items() if v > 0)
    print(f"[{r['mode']}] by thread (% of one core): {by}", flush=True)


def _against_baseline(
    seconds: float, rounds: int, baselines: list[str], port_base: int = PORT_BASE,
    spread: bool = False, sections: Path | None = None, keys: str = "",
) -> list[dict[str, Any]]:  # fmt: skip
    """This tree's companion and each baseline's, taking turns; the ratios printed. The
    first baseline's legs are labelled ``baseline``, the others ``baseline2``, ``baseline3``…
    ``sections``: every leg under the section timer, DIR/MODE-ROUND.json (each tree's own
    :mod:`.sections`), its table printed. ``keys``: every leg secure (``--secure``'s secure
    leg: TLS, access control and MAVLink signing with these keys)."""
    from swarm_tools.bench.sections import table

    results = []
    legs: list[tuple[str, str | None]] = [("current", None)]
    for k, where in enumerate(baselines):
        legs.append(("baseline" if k == 0 else f"baseline{k + 1}", str(Path(where).resolve())))
    for n in range(rounds):
        for mode, src in legs:
            out = None if sections is None else sections.resolve() / f"{mode}-{n + 1}.json"
            r = measure(seconds, "secure" if keys else mode, keys, src=src, port_base=port_base,
                        spread=spread, sections=out, label=mode)  # fmt: skip
            if out is not None:
                r["sections"] = json.loads(out.read_text())
            results.append(r)
            _print(r)
            if out is not None:
                print("\n".join(table(r["sections"])), flush=True)
    cpu = {m: [r["cpu_pct_core"] for r in results if r["mode"] == m] for m, _ in legs}
    for (mode, src), values in zip(legs, cpu.values(), strict=True):
        print(f"{mode} ({src or '.'}): CPU {', '.join(f'{c:.2f}' for c in values)} % of one core")
    for mode, _ in legs[1:]:
        ratio = sum(cpu["current"]) / max(sum(cpu[mode]), 1e-9)
        print(f"current / {mode} CPU: {ratio:.2f}")
    return results


def _sweep(
    seconds: float, rounds: int, setting: str, values: list[Any], port_base: int = PORT_BASE,
    spread: bool = False,
) -> list[dict[str, Any]]:  # fmt: skip
    """This tree's companion with :func:`measure`'s ``setting`` at each of ``values`` in turn
    (legs labelled ``position_hz=20`` …), ``rounds`` times; the ratios to the first printed."""
    results = []
    for _ in range(rounds):
        for value in values:
            results.append(measure(seconds, f"{setting}={value:g}", port_base=port_base,
                                   spread=spread, **{setting: value}))  # fmt: skip
            _print(results[-1])
    cpu = {v: [r["cpu_pct_core"] for r in results if r["mode"] == f"{setting}={v:g}"]
           for v in values}  # fmt: skip
    for value, cpus in cpu.items():
        print(f"{setting} {value:g}: CPU {', '.join(f'{c:.2f}' for c in cpus)} % of one core")
    for value in values[1:]:
        ratio = sum(cpu[value]) / max(sum(cpu[values[0]]), 1e-9)
        print(f"{setting} {value:g} / {values[0]:g} CPU: {ratio:.2f}")
    return results


def _against_router(seconds: float, rounds: int, port: int) -> list[dict[str, Any]]:
    """The peer mesh (``plain``) and the routed setup (``router``), taking turns; the ratio
    printed."""
    results = []
    for _ in range(rounds):
        for mode in ("plain", "router"):
            results.append(measure(seconds, mode, router_port=port if mode == "router" else 0))
            _print(results[-1])
    cpu = {m: [r["cpu_pct_core"] for r in results if r["mode"] == m] for m in ("plain", "router")}
    for mode, values in cpu.items():
        print(f"{mode}: CPU {', '.join(f'{c:.2f}' for c in values)} % of one core")
    print(
        f"router / plain (peer mesh) CPU: {sum(cpu['router']) / max(sum(cpu['plain']), 1e-9):.2f}"
    )
    return results


def _bench_keys() -> str:
    """A fresh keys directory for the companion and the 24 fake vehicles."""
    from swarm_tools.keys import ensure_keys

    keys = Path(tempfile.mkdtemp()) / "keys"
    ensure_keys(keys, SWARM, range(N_FAKE + 1))
    return str(keys)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument(
        "--secure", action="store_true", help="A/B: plain then TLS + ACL + MAVLink signing"
    )
    ap.add_argument("--rounds", type=int, default=2, help="with --secure: A/B pairs")
    ap.add_argument(
        "--baseline-src", action="append", default=[],
        help="A/B: this tree against the checkout at this path (repeat for more)",
    )  # fmt: skip
    ap.add_argument(
        "--topology", choices=("peer", "router"), default="peer",
        help="router: A/B of the peer mesh against client mode through one router",
    )  # fmt: skip
    ap.add_argument("--router-port", type=int, default=47701, help="with --topology router")
    ap.add_argument(
        "--port-base", type=int, default=PORT_BASE,
        help="the autopilot link's port; the simulator's is +40, Zenoh's +1",
    )  # fmt: skip
    ap.add_argument(
        "--spread", action="store_true",
        help="the fake vehicles publish at their own phases of the period, not in one burst",
    )  # fmt: skip
    ap.add_argument("--mavsdk", action="store_true", help="one more leg: the MAVSDK driver")
    ap.add_argument("--profile", type=Path, help="one more leg under cProfile, output here")
    ap.add_argument("--sections", type=Path, help="one more leg: CPU by section, output here")
    for name, (kind, what) in SWEEPS.items():
        ap.add_argument("--" + name.replace("_", "-"), type=kind, nargs="+", default=[],
                        help=f"A/B: {what}, each in turn, --rounds times")  # fmt: skip
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()
    results: list[dict[str, Any]] = []
    where: dict[str, Any] = {"port_base": args.port_base, "spread": args.spread}
    swept_all = [name for name in SWEEPS if getattr(args, name)]
    if len(swept_all) > 1:
        ap.error("one sweep at a time: " + ", ".join(f"--{n.replace('_', '-')}" for n in swept_all))
    swept = swept_all[0] if swept_all else None
    if swept is not None:
        results = _sweep(args.seconds, args.rounds, swept, getattr(args, swept), **where)
    elif args.topology == "router":
        results = _against_router(args.seconds, args.rounds, args.router_port)
    elif args.baseline_src:
        if args.sections:
            args.sections.mkdir(parents=True, exist_ok=True)
        results = _against_baseline(
            args.seconds, args.rounds, args.baseline_src, args.port_base, args.spread,
            args.sections, _bench_keys() if args.secure else "",
        )  # fmt: skip
    elif not args.secure:
        results.append(measure(args.seconds, port_base=args.port_base, spread=args.spread))
        _print(results[-1])
    else:
        keys = _bench_keys()
        for _ in range(args.rounds):
            for mode in ("plain", "secure"):
                results.append(measure(args.seconds, mode, str(keys), **where))
                _print(results[-1])
        for mode in ("plain", "secure"):
            cpu = [r["cpu_pct_core"] for r in results if r["mode"] == mode]
            print(f"{mode}: CPU {', '.join(f'{c:.2f}' for c in cpu)} % of one core")
    if args.mavsdk:
        results.append(measure(args.seconds, "mavsdk", driver="mavsdk", **where))
        _print(results[-1])
    if args.profile:
        args.profile.mkdir(parents=True, exist_ok=True)
        out = args.profile.resolve() / "companion.prof"
        results.append(measure(args.seconds, "profiled", profile=out, **where))
        _print(results[-1])
        print(f"profile: {out}")
    if args.sections and not args.baseline_src:
        from swarm_tools.bench.sections import table

        args.sections.mkdir(parents=True, exist_ok=True)
        out = args.sections.resolve() / "sections.json"
        results.append(measure(args.seconds, "sections", sections=out, **where))
        _print(results[-1])
        results[-1]["sections"] = json.loads(out.read_text())
        print("\n".join(table(results[-1]["sections"])))
    if args.json:
        args.json.write_text(json.dumps({"seconds": args.seconds, "runs": results}, indent=1))


if __name__ == "__main__":
    main()
