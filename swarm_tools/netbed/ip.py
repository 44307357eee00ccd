"""Running ``ip`` and ``tc``, and commands inside a namespace (``ip netns exec``)."""

from __future__ import annotations

import shutil
import subprocess


class NetbedError(RuntimeError):
    """An ``ip`` or ``tc`` command failed; the message has the command and its error."""


def in_netns(netns: str, command: list[str]) -> list[str]:
    """``command`` run inside ``netns``."""
    return ["ip", "netns", "exec", netns, *command]


def run(command: list[str], check: bool = True, stdin: str | None = None) -> str:
    """Run ``command``; its output (raises :class:`NetbedError` on failure if ``check``)."""
    done = subprocess.run(command, input=stdin, capture_output=True, text=True, check=False)
    if check and done.returncode != 0:
        raise NetbedError(f"{' '.join(command)}: {done.stderr.strip() or done.returncode}")
    return done.stdout


def tc_batch(netns: str, lines: list[str]) -> None:
    """Many ``tc`` commands in one process (``tc -batch -``) inside ``netns``."""
    if lines:
        run(in_netns(netns, ["tc", "-batch", "-"]), stdin="\n".join(lines) + "\n")


def missing_tools() -> list[str]:
    """The programs the bed needs that are not on PATH."""
    return [t for t in ("ip", "tc") if shutil.which(t) is None]
