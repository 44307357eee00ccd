"""``swarm cmd start|hold|land|return [--vehicle N]``: an operator command over Zenoh.

The command goes to ``swarm/<swarm>/cmd`` (every vehicle) or ``swarm/<swarm>/cmd/<N>``
with a fresh id; a vehicle acknowledges by echoing that id in its status
(``swarm/<swarm>/status/<id>``). Prints who acknowledged; exit status 0 only if every
vehicle addressed did (with no ``--vehicle``: every vehicle that is alive).
"""

from __future__ import annotations

import argparse
import json
import threading
import time
import uuid
from typing import Any

import zenoh

from companion.bus.zenoh_bus import zenoh_config
from companion.config import ZenohConfig


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("command", choices=["start", "hold", "land", "return"])
    p.add_argument("--vehicle", type=int, help="one vehicle (default: all)")
    p.add_argument("--swarm", default="alpha")
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint (repeatable)")
    p.add_argument(
        "--timeout", type=float, default=3.0, help="seconds to wait for acknowledgements"
    )


def send(
    command: str, swarm: str, connect: list[str], vehicle: int | None, timeout: float
) -> tuple[set[int], set[int]]:
    """Send and wait; returns (addressed, acknowledged) vehicle ids."""
    cmd_id = uuid.uuid4().hex
    acked: set[int] = set()
    alive: set[int] = set()
    lock = threading.Lock()
    session = zenoh.open(zenoh_config(ZenohConfig(connect=connect)))
    try:

        def on_status(sample: Any) -> None:
            try:
                status = json.loads(sample.payload.to_bytes())
            except ValueError:
                return
            if status.get("last_command_id") == cmd_id:
                with lock:
                    acked.add(int(status["vehicle"]))

        def on_alive(sample: Any) -> None:
            tail = str(sample.key_expr).rsplit("/", 1)[-1]
            if tail.isdigit() and sample.kind == zenoh.SampleKind.PUT:
                with lock:
                    alive.add(int(tail))

        status_sub = session.declare_subscriber(f"swarm/{swarm}/status/*", on_status)
        alive_sub = session.liveliness().declare_subscriber(
            f"swarm/{swarm}/alive/*", on_alive, history=True
        )
        # Speak once the addressed vehicles are seen present (bounded by half the timeout).
        meet = time.monotonic() + timeout / 2
        while time.monotonic() < meet:
            with lock:
                if (vehicle in alive) if vehicle is not None else bool(alive):
                    break
            time.sleep(0.02)
        key = f"swarm/{swarm}/cmd" + (f"/{vehicle}" if vehicle is not None else "")
        session.put(key, json.dumps({"cmd": command, "id": cmd_id}).encode())
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with lock:
                wanted = {vehicle} if vehicle is not None else set(alive)
                if wanted and wanted <= acked:
                    break
            time.sleep(0.05)
        status_sub.undeclare()
        alive_sub.undeclare()
        with lock:
            return ({vehicle} if vehicle is not None else set(alive)), set(acked)
    finally:
        session.close()


def main(args: argparse.Namespace) -> int:
    addressed, acked = send(args.command, args.swarm, args.connect, args.vehicle, args.timeout)
    for vid in sorted(addressed | acked):
        print(f"vehicle {vid}: {'acknowledged' if vid in acked else 'no acknowledgement'}")
    if not addressed:
        print("no vehicle alive")
    return 0 if addressed and addressed <= acked else 1
