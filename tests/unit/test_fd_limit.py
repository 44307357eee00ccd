"""A process short of file descriptors: a clear error at start (exit 2), never a panic
or a daemon that neither flies nor exits (swarm_common/fd_limit.py)."""

from __future__ import annotations

import errno
import os
import resource
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from swarm_common.fd_limit import describe, ensure

ROOT = Path(__file__).resolve().parents[2]
PLAIN = "swarm: fdtest\nzenoh: {security: {mode: plain}}\n"


def _limited(soft: int, hard: int) -> Callable[[], None]:
    return lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_a_companion_under_a_low_open_file_limit_says_so_and_exits_2(tmp_path: Path) -> None:
    """At 12 descriptors Zenoh's runtime panicked at start ("Failed to init rx", exit 1
    with a Rust backtrace); at 16 the warm-up's import failed and the process then hung,
    deaf to SIGTERM."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text(PLAIN)
    run = subprocess.run(
        [sys.executable, "-m", "swarm_tools.cli", "companion", "--config", str(cfg),
         "--vehicle-id", "0", "--mavlink", "udpin:127.0.0.1:33990",
         "--zenoh-listen", "tcp/127.0.0.1:33991"],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
        text=True, timeout=60, preexec_fn=_limited(12, 12),
    )  # fmt: skip
    assert run.returncode == 2, (run.returncode, run.stderr[-2000:])
    assert "Traceback" not in run.stderr and "panicked" not in run.stderr, run.stderr[-2000:]
    assert "cannot start vehicle 0: the open-file limit is 12 (hard 12)" in run.stderr


def test_the_soft_limit_is_raised_up_to_the_hard_one() -> None:
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    try:
        resource.setrlimit(resource.RLIMIT_NOFILE, (64, hard))
        assert ensure(128) is None
        assert resource.getrlimit(resource.RLIMIT_NOFILE)[0] == 128
        if hard != resource.RLIM_INFINITY:
            assert ensure(hard + 1) is not None  # beyond the hard limit: said, not raised
    finally:
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_zenohs_out_of_descriptors_text_names_the_limit() -> None:
    zen = RuntimeError("Unable to create POSIX shm segment: OS error 24 at segment.rs:85.")
    assert "open-file limit is" in describe(zen)
    assert "open-file limit is" in describe(OSError(errno.EMFILE, "Too many open files"))
    assert describe(OSError(errno.EADDRINUSE, "Address already in use")).endswith("in use")
