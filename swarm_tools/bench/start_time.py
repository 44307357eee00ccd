"""Start to first tick of one companion: cold (a fresh compile cache), warm (the cache a
previous start filled), and after ``swarm warmup`` on a fresh cache (what an install does).

    python -m swarm_tools.bench.start_time [--json FILE]

Each start is a real ``swarm companion`` process (its autopilot link waits for a simulator
that is not there: the first tick comes anyway, in the connect state); the time is from
the process start to its first tick record on disk. ``NUMBA_CACHE_DIR`` points at a fresh
folder for the cold and the warmed-up runs.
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

PORT = 17100  # Zenoh listen; the autopilot link is on PORT + 1
COMPANION = """swarm: startbench
zenoh: {mode: peer, listen: ["tcp/127.0.0.1:%d"], security: {mode: plain}}
autopilot: {url: "udpin:127.0.0.1:%d"}
tick_log: %s
"""


def first_tick(cache: Path, tmp: Path, timeout: float = 180.0) -> float:
    """Seconds from starting a companion to its first tick record."""
    log = tmp / "ticks.jsonl"
    log.unlink(missing_ok=True)
    cfg = tmp / "companion.yaml"
    cfg.write_text(COMPANION % (PORT, PORT + 1, log))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    cmd = [sys.executable, "-m", "swarm_tools.cli", "companion", "--config", str(cfg)]
    start = time.monotonic()
    proc = subprocess.Popen(
        [*cmd, "--vehicle-id", "0"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        while time.monotonic() - start < timeout:
            if log.exists() and log.read_text().count("\n"):
                return time.monotonic() - start
            if proc.poll() is not None:
                raise RuntimeError(f"the companion exited with {proc.returncode}")
            time.sleep(0.02)
        raise RuntimeError("no first tick")
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def warmup(cache: Path) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    start = time.monotonic()
    subprocess.run([sys.executable, "-m", "swarm_tools.cli", "warmup"], env=env, check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    return time.monotonic() - start


def run() -> dict[str, Any]:
    tmp = Path(tempfile.mkdtemp())
    cold_cache, fresh_cache = tmp / "cold", tmp / "fresh"
    cold = first_tick(cold_cache, tmp)
    warm = first_tick(cold_cache, tmp)
    warmup_s = warmup(fresh_cache)
    after = first_tick(fresh_cache, tmp)
    return {
        "cold_s": cold, "warm_s": warm, "warmup_s": warmup_s, "after_warmup_s": after,
        "goal_s": 5.0,
    }  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", type=Path, help="write the result here")
    args = p.parse_args()
    r = run()
    print(
        f"start → first tick: cold {r['cold_s']:.1f} s, warm {r['warm_s']:.1f} s; "
        f"swarm warmup on a fresh cache {r['warmup_s']:.1f} s, then start → first tick "
        f"{r['after_warmup_s']:.1f} s (goal < {r['goal_s']:.0f} s on a fresh install)"
    )
    if args.json:
        args.json.write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
