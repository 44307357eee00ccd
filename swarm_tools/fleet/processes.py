"""The launcher's child processes: started as fresh interpreters, stopped in order.

Every child runs ``python -P -m swarm_tools.cli <subcommand>`` (-P: never the
user's directory first, whatever packages it holds) in its own session (a Ctrl-C at the
terminal reaches only the launcher, which then stops the children in order) and is told
by the kernel to terminate if the launcher dies, so nothing outlives a crashed launcher.
Children are exec'd, never forked from a process that holds a Zenoh session.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path as FsPath

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec
    with contextlib.suppress(OSError, AttributeError):  # not Linux: the orderly stop applies
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def _nice_own_autogroup(nice: int) -> None:
    """Give this process's autogroup the niceness ``nice`` (Linux with autogroup scheduling,
    the default of most desktop distributions). There the CPU is shared between groups
    first, one per session, and a process's nice only ranks it within its group; a child
    in a session of its own is a group of its own, at nice 0 whatever its process's
    niceness. So 25 companions each in their own session took 25 shares against the
    simulator's one, at nice 5 as at nice 0: the simulator waited on the run queue 90 % of
    the time and fell behind real time at half speed (2026-12-17)."""
    with contextlib.suppress(OSError), open("/proc/self/autogroup", "w") as f:
        f.write(str(nice))


def _before_exec(nice: int) -> Callable[[], None]:
    """What a child runs between fork and exec (after ``setsid``): die with the launcher,
    then lower its priority by ``nice``, its session's scheduling group's too."""

    def run() -> None:
        if sys.platform == "linux":
            _die_with_parent()
        with contextlib.suppress(OSError):
            own = os.nice(nice)
            if sys.platform == "linux":
                _nice_own_autogroup(own)  # as the launcher's, plus ``nice``

    return run


SWARM = [sys.executable, "-P", "-m", "swarm_tools.cli"]


class Processes:
    """Named child processes with their logs in one folder (``command`` + each's args)."""

    def __init__(self, logs: FsPath, command: list[str] | None = None) -> None:
        logs.mkdir(parents=True, exist_ok=True)
        self.logs = logs
        self.command = SWARM if command is None else command
        self.children: dict[str, subprocess.Popen[bytes]] = {}
        self.args: dict[str, list[str]] = {}
        self.wraps: dict[str, list[str]] = {}  # a prefix per child (``ip netns exec NS``)
        self.nice: dict[str, int] = {}  # niceness added to a child's (0: the launcher's)

    def log(self, name: str) -> FsPath:
        return self.logs / f"{name}.log"

    def start(
        self, name: str, args: list[str], wrap: list[str] | None = None, nice: int = 0
    ) -> subprocess.Popen[bytes]:
        """Start ``name``: ``wrap`` (e.g. ``ip netns exec NS``) + command, ``nice`` lower in
        priority than the launcher; both are kept for restarts."""
        self.args[name] = args
        self.wraps[name] = list(wrap or [])
        self.nice[name] = nice
        return self._spawn(name, "wb")

    def restart(self, name: str) -> subprocess.Popen[bytes]:
        """Start ``name`` again with its arguments (it must have ended); its log goes on."""
        with open(self.log(name), "ab") as log:
            log.write(f"=== launcher: {name} started again ===\n".encode())
        return self._spawn(name, "ab")

    def _spawn(self, name: str, mode: str) -> subprocess.Popen[bytes]:
        with open(self.log(name), mode) as log:
            command = [*self.wraps.get(name, []), *self.command, *self.args[name]]
            proc = subprocess.Popen(
                command, stdin=subprocess.DEVNULL,
                stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                preexec_fn=_before_exec(self.nice.get(name, 0)),
            )  # fmt: skip
        self.children[name] = proc
        return proc

    def tail(self, name: str, lines: int = 8) -> list[str]:
        """The last ``lines`` lines of ``name``'s log (none if it cannot be read)."""
        try:
            with open(self.log(name), "rb") as f:
                f.seek(0, 2)
                f.seek(max(0, f.tell() - 8192))
                text = f.read().decode(errors="replace")
        except OSError:
            return []
        return [line for line in text.splitlines() if line.strip()][-lines:]

    def exited(self) -> dict[str, int]:
        """Children that have ended, with their exit status."""
        return {n: p.returncode for n, p in self.children.items() if p.poll() is not None}

    def stop(self, names: list[str], timeout: float = 10.0) -> dict[str, int]:
        """SIGTERM ``names`` together, wait, SIGKILL whoever is left; their exit statuses."""
        procs = {n: self.children[n] for n in names if n in self.children}
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for p in procs.values():
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5.0)
        return {n: p.returncode for n, p in procs.items()}

    def kill_all(self) -> None:
        for p in self.children.values():
            if p.poll() is None:
                p.kill()
        for p in self.children.values():
            with contextlib.suppress(subprocess.TimeoutExpired):  # uninterruptible sleep
                p.wait(5.0)
