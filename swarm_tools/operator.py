"""``swarm cmd start|hold|land|return [--vehicle N]``: an operator command over Zenoh.

The command goes to every vehicle or to vehicle N (keys and JSON of
:mod:`companion.bus.vocabulary`) with a fresh id; a vehicle acknowledges by echoing that id
in its status. Prints who acknowledged; exit status 0 only if every vehicle addressed did
(with no ``--vehicle``: every vehicle that is alive).
"""

from __future__ import annotations

import argparse
import time
from typing import Literal

from companion.mission.states import Command
from swarm_common.config import cli_number
from swarm_tools.fleet.watcher import REPEAT_S, SwarmWatcher
from swarm_tools.security_args import security_arguments, security_from_args

# How long an operator waits for every addressed vehicle's acknowledgement (a loaded
# companion computer or a lossy link can take a few seconds).
ACK_TIMEOUT_S = 5.0
SETTLE_S = 0.5  # s with no vehicle newly heard before a swarm with no roster is all there


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("command", choices=[c.value for c in Command])
    p.add_argument(
        "--vehicle", type=cli_number(0, 243, integer=True), help="one vehicle (default: all)"
    )
    p.add_argument("--swarm", default="alpha")
    security_arguments(p, roster=True)
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint (repeatable)")
    p.add_argument("--client", action="store_true", help="connect as a client of a router")
    p.add_argument(
        "--timeout",
        type=cli_number(0, 600, above=True),
        default=ACK_TIMEOUT_S,
        help=f"seconds to wait for acknowledgements (default {ACK_TIMEOUT_S:g})",
    )


def send_and_wait(
    watcher: SwarmWatcher, command: Command, vehicle: int | None, timeout: float
) -> tuple[set[int], set[int]]:
    """Send once the addressed vehicles are present (with no ``vehicle``: the watcher's roster,
    or, with none, whoever is alive once no one new was heard for ``SETTLE_S``), waiting at
    most half of ``timeout``; say it again every ``REPEAT_S`` to those addressed who have not
    acknowledged (one heard only after the send missed it). Returns (addressed, acknowledged)."""

    def addressed() -> set[int]:
        return {vehicle} if vehicle is not None else watcher.alive

    awaited = {vehicle} if vehicle is not None else set(watcher.roster)
    meet = time.monotonic() + timeout / 2
    heard, steady_since = set[int](), time.monotonic()
    while (now := time.monotonic()) < meet:
        alive = watcher.alive
        if alive != heard:
            heard, steady_since = alive, now
        if alive and awaited <= alive and (awaited or now - steady_since >= SETTLE_S):
            break
        time.sleep(0.02)
    cmd_id = watcher.send(command, vehicle)
    deadline = time.monotonic() + timeout
    said_at = time.monotonic()
    while (now := time.monotonic()) < deadline:
        wanted, acked = addressed(), watcher.acknowledged(cmd_id)
        if wanted and wanted <= acked:
            break
        if now - said_at >= REPEAT_S:
            watcher.repeat(cmd_id, sorted(wanted & watcher.alive - acked))
            said_at = now
        time.sleep(0.05)
    return addressed(), watcher.acknowledged(cmd_id)


def main(args: argparse.Namespace) -> int:
    mode: Literal["peer", "client"] = "client" if args.client else "peer"
    with SwarmWatcher(args.swarm, args.connect, mode, security_from_args(args)) as watcher:
        addressed, acked = send_and_wait(watcher, Command(args.command), args.vehicle, args.timeout)
    for vid in sorted(addressed | acked):
        print(f"vehicle {vid}: {'acknowledged' if vid in acked else 'no acknowledgement'}")
    if not addressed:
        print("no vehicle alive")
    return 0 if addressed and addressed <= acked else 1
