"""The ``zenoh.threads`` setting: the ZENOH_RUNTIME it sets, and that Zenoh obeys it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from companion.bus.zenoh_threads import LEAN, RUNTIME_ENV, choose_threads, runtime_spec
from companion.config import ZenohConfig

# A fresh process (Zenoh reads ZENOH_RUNTIME once per process): a listening session, then
# its threads' names without their numbers.
_THREADS = """
import json, os, time, zenoh
c = zenoh.Config()
c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
s = zenoh.open(c)
time.sleep(0.3)
names = {open(f"/proc/self/task/{t}/comm").read().strip().rstrip("0123456789").rstrip("-")
         for t in os.listdir("/proc/self/task")}
print(json.dumps(sorted(names)))
s.close()
"""


def _thread_kinds(runtime: str | None) -> set[str]:
    env = {k: v for k, v in os.environ.items() if k != RUNTIME_ENV}
    if runtime is not None:
        env[RUNTIME_ENV] = runtime
    out = subprocess.run(
        [sys.executable, "-c", _THREADS], env=env, capture_output=True, text=True, timeout=60,
        check=True,
    )  # fmt: skip
    return set(json.loads(out.stdout.splitlines()[-1]))


def test_lean_is_the_default_and_zenoh_leaves_zenohs_own() -> None:
    assert ZenohConfig().threads == "lean"
    assert runtime_spec("lean") == LEAN
    assert runtime_spec("zenoh") is None
    with pytest.raises(ValidationError):
        ZenohConfig(threads="many")  # type: ignore[arg-type]


def test_choose_threads_sets_the_variable_unless_it_is_set() -> None:
    env: dict[str, str] = {}
    assert choose_threads("lean", env) == LEAN and env == {RUNTIME_ENV: LEAN}
    env = {}
    assert choose_threads("zenoh", env) is None and env == {}
    mine = "(rx: (worker_threads: 2))"
    env = {RUNTIME_ENV: mine}
    assert choose_threads("lean", env) == mine and env == {RUNTIME_ENV: mine}


def test_zenoh_obeys_the_lean_runtimes() -> None:
    """Lean: no accept or dial runtime of its own (handed over to rx, started with the
    first link); Zenoh's defaults have them. A spec Zenoh did not read would leave them there."""
    default, lean = _thread_kinds(None), _thread_kinds(LEAN)
    assert {"acc", "net"} <= default
    assert "app" in lean
    assert not {"acc", "net"} & lean


_MAIN = """
import argparse, os, sys
import companion.runtime
def stop(*_a, **_k):
    raise ValueError("stopped before anything opens")
companion.runtime.build_companion = stop
from companion.cli import add_arguments, main
p = argparse.ArgumentParser()
add_arguments(p)
main(p.parse_args(sys.argv[1:]))
print(os.environ.get("ZENOH_RUNTIME"))
"""


@pytest.mark.parametrize("threads", ["lean", "zenoh"])
def test_the_daemon_sets_zenoh_runtime_from_its_config(tmp_path: Path, threads: str) -> None:
    cfg = tmp_path / "companion.yaml"
    cfg.write_text(f"zenoh: {{threads: {threads}}}\n")
    env = {k: v for k, v in os.environ.items() if k != RUNTIME_ENV}
    out = subprocess.run(
        [sys.executable, "-c", _MAIN, "--vehicle-id", "3", "--config", str(cfg)], env=env,
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    assert out.stdout.splitlines()[-1] == (LEAN if threads == "lean" else "None")
