"""``swarm replay TLOG_DIR [--to URL] [--speed X]``: a recorded flight back on the wire.

Reads every ``*.tlog`` in the folder (``swarm fleet`` writes ``tlogs/vehicleN.tlog``: each
frame after an 8-byte big-endian µs timestamp, pymavlink's format), merges them in time
order and sends each frame as it was received, at its recorded pace (``--speed``: times
faster; 0 as fast as possible), to a MAVLink URL: a ground station, MAVProxy or
``swarm monitor`` sees the autopilots again. The companion's own messages (component 191,
what it sent to the autopilot) are left out unless ``--all``.
"""

from __future__ import annotations

import argparse
import heapq
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from swarm_common.config import cli_number

COMPANION_COMPONENT = 191  # MAV_COMP_ID_ONBOARD_COMPUTER: what the companion sent


class Frame(NamedTuple):
    t: float  # s, wall clock of the recording
    data: bytes
    component: int  # the sender's component id


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("tlogs", help="folder of .tlog files (e.g. out/fleet/tlogs), or one .tlog")
    p.add_argument("--to", default="udpout:127.0.0.1:14550", help="MAVLink URL to send to")
    p.add_argument(
        "--speed", type=cli_number(0, 1000), default=1.0, help="times real time (0: no waiting)"
    )
    p.add_argument("--all", action="store_true", help="also the companion's own messages")


def tlog_files(where: Path) -> list[Path]:
    """The tlogs at ``where`` (a file, or every ``*.tlog`` in a folder, sorted)."""
    return [where] if where.is_file() else sorted(where.glob("*.tlog"))


def read_tlog(path: Path) -> Iterator[Frame]:
    """Every frame pymavlink parses from one tlog, with its recorded time."""
    from pymavlink import mavutil

    log: Any = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    try:
        while (msg := log.recv_msg()) is not None:
            if msg.get_type() == "BAD_DATA":
                continue
            yield Frame(float(msg._timestamp), bytes(msg.get_msgbuf()), msg.get_srcComponent())
    finally:
        log.close()


def merged(paths: Iterable[Path], include_companion: bool = False) -> Iterator[Frame]:
    """The frames of every tlog in one time order (each tlog is already in its own)."""
    frames = heapq.merge(*(read_tlog(p) for p in paths), key=lambda f: f.t)
    return (f for f in frames if include_companion or f.component != COMPANION_COMPONENT)


def play(frames: Iterable[Frame], send: Any, speed: float) -> int:
    """Send every frame through ``send(bytes)`` at ``speed`` × its pace; returns the count."""
    count, start, t0 = 0, time.monotonic(), None
    for f in frames:
        t0 = f.t if t0 is None else t0
        if speed > 0:
            delay = start + (f.t - t0) / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        send(f.data)
        count += 1
    return count


def main(args: argparse.Namespace) -> int:
    from pymavlink import mavutil

    paths = tlog_files(Path(args.tlogs))
    if not paths:
        print(f"swarm replay: no .tlog at {args.tlogs}", file=sys.stderr)
        return 2
    try:
        out: Any = mavutil.mavlink_connection(args.to, source_system=255)
    except (OSError, ValueError) as err:
        print(f"swarm replay: cannot open {args.to}: {err}", file=sys.stderr)
        return 2
    try:
        n = play(merged(paths, args.all), out.write, args.speed)
    finally:
        out.close()
    print(f"replay: sent {n} messages from {len(paths)} tlogs to {args.to}")
    return 0
