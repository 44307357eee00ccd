"""Shared helpers for tests against the simulator: fleets on private ports, clients."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from sim_bridge.config import FleetConfig
from sim_bridge.fleet import FleetThread
from tests.integration.ports import PortBlock

NAN = math.nan


def fleet_config(block: PortBlock, **kw: Any) -> FleetConfig:
    """A fleet on the test's own block of ports (API and GCS links; ``ports=`` overrides)."""
    ports: dict[str, int | None] = {
        "api_local": block.api_local,
        "api_remote": block.api_remote,
        "gcs_local": block.gcs_local,
        "gcs_remote": block.gcs_remote,
    }
    ports.update(kw.pop("ports", {}))
    kw.setdefault("ready_after", 1.0)
    return FleetConfig(ports=ports, **kw)


@contextmanager
def running(cfg: FleetConfig) -> Iterator[FleetThread]:
    ft = FleetThread(cfg)
    ft.start()
    try:
        yield ft
    finally:
        ft.stop()


@contextmanager
def client(port: int) -> Iterator[Any]:
    """A GCS-like pymavlink client listening on ``port`` (sysid 245, compid 190)."""
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=245, source_component=190, dialect="ardupilotmega"
    )
    try:
        yield conn
    finally:
        conn.close()


def recv(
    conn: Any,
    kind: str | list[str],
    timeout: float = 5.0,
    where: Callable[[Any], bool] = lambda m: True,
) -> Any:
    """The next message of ``kind`` that satisfies ``where``, or None after ``timeout``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None and where(msg):
            return msg
    return None


def drain(conn: Any, limit: int = 100_000) -> int:
    """Read and discard what waits on ``conn`` (at most ``limit`` messages); how many.

    A client left idle while the test talks on another link fills its socket's receive
    buffer with telemetry, and the kernel then drops the reply the test waits for."""
    for n in range(limit):
        if conn.recv_match(blocking=False) is None:
            return n
    return limit


def command(conn: Any, sysid: int, cmd: int, *params: float, timeout: float = 3.0) -> int | None:
    """Send COMMAND_LONG to (sysid, 1) and return the ACK's result (None if no ACK)."""
    drain(conn)
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(sysid, 1, cmd, 0, *p)
    ack = recv(
        conn, "COMMAND_ACK", timeout, lambda m: m.command == cmd and m.get_srcSystem() == sysid
    )
    return None if ack is None else int(ack.result)


LAND_FAST = {"px4": {"MPC_LAND_SPEED": 1.5}, "ardupilot": {"LAND_SPEED": 150}}
"""Parameters for a descent at 1.5 m/s, within both autopilots' ranges: their defaults (0.7
and 0.5 m/s) spent 4-10 s of a test's flight coming down, where what it asserts is that
LAND ends on the ground disarmed, not how fast."""


SLACK = 3.0  # a shared 2-core machine under load: once, a 1 s wait was not enough


def wait_for(pred: Callable[[], bool], timeout: float) -> bool:
    """Whether ``pred`` came true within ``SLACK × timeout`` (wall clock).

    This is a deadline for what must happen, not a measure of how fast: it returns as soon as
    ``pred`` holds, and a test that asserts a duration measures it (in simulated time)."""
    deadline = time.monotonic() + SLACK * timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return False


VEL_ONLY = 0x0DC7  # 3527: ignore position, acceleration, yaw and yaw rate


def send_velocity(conn: Any, sysid: int, vn: float, ve: float, vd: float, frame: int = 1) -> None:
    """One velocity-only SET_POSITION_TARGET_LOCAL_NED to (sysid, 1)."""
    conn.mav.set_position_target_local_ned_send(
        0, sysid, 1, frame, VEL_ONLY, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0
    )


def stream_velocity(
    conn: Any,
    sysid: int,
    v: tuple[float, float, float],
    seconds: float,
    rate: float = 20.0,
    until: Callable[[], bool] | None = None,
    count: bool = False,
) -> Any:
    """Stream a velocity setpoint at ``rate`` Hz for ``seconds`` (or until ``until()``).

    Returns the vehicle's LOCAL_POSITION_NED received meanwhile, or with ``count`` the
    number of setpoints sent.
    """
    seen = []
    sent = 0
    period = 1.0 / rate
    next_send = time.monotonic()
    end = next_send + seconds
    while time.monotonic() < end and not (until is not None and until()):
        now = time.monotonic()
        if now >= next_send:
            send_velocity(conn, sysid, *v)
            sent += 1
            next_send += period
        msg = conn.recv_match(
            type="LOCAL_POSITION_NED", blocking=True, timeout=max(0.0, next_send - now)
        )
        if msg is not None and msg.get_srcSystem() == sysid:
            seen.append(msg)
    return sent if count else seen
