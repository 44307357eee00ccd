"""Coverage-guided fuzzing of the pure parsers with atheris, for a fixed budget.

    python -m swarm_tools.bench.fuzz_coverage [--runs 50000] [--seconds 120]
                                              [--targets codec command ...] [--out out/bench]

Each target runs in its own process (libFuzzer exits the process when done) for ``--runs``
inputs or ``--seconds``, whichever comes first, with a 10 s per-input timeout (a hang) and
a 2 GiB RSS limit (unbounded growth). A target accepts only its parser's documented error;
anything else is a finding: the process fails and leaves ``crash-*`` in the output folder.

Targets: ``codec`` (companion.bus.codec.decode), ``command`` (decode_command and
Status.from_json), ``keys`` (SwarmKeys.vehicle_in), ``driver`` (one datagram through
MavlinkDriver.poll: the message → Telemetry path), ``sim`` (one datagram through
sim_bridge.link.dispatch into an Autopilot, then a tick), ``config`` (a YAML file through
load_model for the companion, simulator and fleet models).

Needs the optional extra ``fuzz`` (``pip install -e '.[fuzz]'``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

TARGETS = ("codec", "command", "keys", "driver", "sim", "config")


def _codec() -> Callable[[bytes], None]:
    from companion.bus import codec

    def one(data: bytes) -> None:
        vid = int.from_bytes(data[:2], "little") if len(data) >= 2 else 0
        with contextlib.suppress(codec.PayloadError):
            codec.decode(data[2:], vid)

    return one


def _command() -> Callable[[bytes], None]:
    from companion.bus.vocabulary import FormatError, Status, decode_command

    def one(data: bytes) -> None:
        for parse in (decode_command, Status.from_json):
            with contextlib.suppress(FormatError):
                parse(data)

    return one


def _keys() -> Callable[[bytes], None]:
    from companion.bus.vocabulary import SwarmKeys

    keys = SwarmKeys("s")

    def one(data: bytes) -> None:
        text = data.decode("utf-8", "replace")
        vid = keys.vehicle_in(text, "state")
        assert vid is None or keys.state(vid) == text

    return one


def _driver_target() -> Callable[[bytes], None]:
    from swarm_tools.bench.fuzz_harness import DriverHarness

    h = DriverHarness()
    return h.feed


def _sim_target() -> Callable[[bytes], None]:
    from swarm_tools.bench.fuzz_harness import SimHarness

    h = SimHarness()
    return h.feed


def _config() -> Callable[[bytes], None]:
    from companion.config import CompanionConfig
    from sim_bridge.config import FleetConfig
    from swarm_common.config import ConfigError, load_model
    from swarm_tools.fleet.config import FleetRunConfig

    path = Path(tempfile.mkdtemp(prefix="fuzzcfg")) / "c.yaml"

    def one(data: bytes) -> None:
        path.write_bytes(data)
        for model in (CompanionConfig, FleetConfig, FleetRunConfig):
            with contextlib.suppress(ConfigError):
                load_model(path, model)

    return one


MAKERS: dict[str, Callable[[], Callable[[bytes], None]]] = {
    "codec": _codec, "command": _command, "keys": _keys, "driver": _driver_target,
    "sim": _sim_target, "config": _config,
}  # fmt: skip


def seeds(target: str) -> list[bytes]:
    """Valid inputs to start a target's corpus from (mutations of them reach deep)."""
    if target == "codec":
        from companion.bus import codec

        msg = codec.StateMsg(3, 7, 1, 0.0, (1.0, 2.0, -8.0), (0.5, 0.0, 0.0), 3.0, 0.5, 0, 1, 9)
        return [b"\x03\x00" + codec.encode(msg)]
    if target == "command":
        from companion.bus.vocabulary import Status, encode_command
        from companion.mission.states import Command

        status = Status(3, "transit", "go", 1, 2.5, True, 4, "start", "x", {"nan": 2}, 1, 9)
        return [encode_command(c, "id-1", 1e9) for c in Command] + [status.to_json()]
    if target == "keys":
        return [b"swarm/s/state/12", b"swarm/s/state/0"]
    if target in ("driver", "sim"):
        from swarm_tools.bench.fuzz_frames import frames

        return [f for _, f in frames(0, 300, 1)]
    return [p.read_bytes() for p in sorted(Path("config").glob("*.yaml"))]


def child(target: str, runs: int, seconds: int, out: Path) -> None:
    """Fuzz ``target`` in this process (does not return: libFuzzer exits)."""
    import atheris

    with atheris.instrument_imports(include=["companion", "sim_bridge", "swarm_common"]):
        one = MAKERS[target]()
    corpus = out / f"corpus-{target}"  # seeded after instrumenting: seeds() imports too
    if not corpus.is_dir():
        corpus.mkdir(parents=True)
        for k, data in enumerate(seeds(target)):
            (corpus / f"seed{k}").write_bytes(data)
    argv = [sys.argv[0], f"-runs={runs}", f"-max_total_time={seconds}", "-timeout=10",
            "-rss_limit_mb=2048", "-max_len=4096", f"-artifact_prefix={out}/{target}-",
            "-print_final_stats=1", str(corpus)]  # fmt: skip
    atheris.Setup(argv, one)
    atheris.Fuzz()


def campaign(target: str, runs: int, seconds: int, out: Path) -> dict[str, Any]:
    """One target in a child process: its exit, executions, coverage and findings."""
    cmd = [sys.executable, "-m", "swarm_tools.bench.fuzz_coverage", "--child", target,
           "--runs", str(runs), "--seconds", str(seconds), "--out", str(out)]  # fmt: skip
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 120, check=False)
    log = proc.stderr
    (out / f"{target}.log").write_text(log)

    def stat(name: str) -> int:
        m = re.findall(rf"stat::{name}:\s+(\d+)", log)
        return int(m[-1]) if m else 0

    cov = re.findall(r"cov: (\d+)", log)
    return {
        "target": target, "exit": proc.returncode, "seconds": round(time.monotonic() - t0, 1),
        "execs": stat("number_of_executed_units"), "coverage": int(cov[-1]) if cov else 0,
        "peak_rss_mb": stat("peak_rss_mb"),
        "findings": sorted(p.name for p in out.glob(f"{target}-*")),
    }  # fmt: skip


def table(results: list[dict[str, Any]]) -> str:
    rows = ["| target | execs | coverage (edges) | peak RSS MB | s | findings |",
            "|---|---:|---:|---:|---:|---|"]  # fmt: skip
    for r in results:
        rows.append(f"| {r['target']} | {r['execs']} | {r['coverage']} | {r['peak_rss_mb']} "
                    f"| {r['seconds']} | {', '.join(r['findings']) or 'none'} |")  # fmt: skip
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50_000, help="inputs per target")
    ap.add_argument("--seconds", type=int, default=120, help="time cap per target")
    ap.add_argument("--targets", nargs="+", choices=TARGETS, default=list(TARGETS))
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--child", choices=TARGETS, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.child, args.runs, args.seconds, Path(args.out))
        return 0
    out = Path(args.out) / "fuzz_coverage"
    out.mkdir(parents=True, exist_ok=True)
    results = [campaign(t, args.runs, args.seconds, out) for t in args.targets]
    print(table(results))
    (out / "fuzz_coverage.json").write_text(json.dumps(results, indent=2))
    bad = [r["target"] for r in results if r["exit"] != 0 or r["findings"]]
    print("FAIL: " + ", ".join(bad) if bad else "PASS: no crash, hang or runaway memory")
    return 1 if bad else 0


if __name__ == "__main__":
    os.environ.setdefault("MAVLINK20", "1")
    sys.exit(main())
