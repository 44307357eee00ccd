"""The digest of every frame a scripted offline fleet sends: a simulator change that claims
"the same bytes on the wire" is checked by running this file against both trees.

    PYTHONPATH=TREE python swarm_tools/bench/sim_frames_digest.py [--realism] [--steps 1500]

Twelve vehicles (PX4, with vehicles 1, 5 and 8 ArduPilot), position and velocity noise,
optionally the realism model, stepped 1 500 times at 50 Hz without pacing: armed and taking
off at step 60, PX4's even vehicles in offboard from step 600, position or velocity setpoints
every fifth step, the first four landing from step 1 200. No socket is bound (each link's
socket and transport are swapped for a recorder before the first step), so it runs anywhere,
in a few seconds. Printed: the frame count and the SHA-256 of (vehicle, link, address, bytes)
in send order. It imports nothing but ``sim_bridge``, so an older tree runs it too.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import socket
from typing import Any

import sim_bridge.fleet as fleet_mod
from sim_bridge.config import FleetConfig
from sim_bridge.fleet import Fleet
from sim_bridge.modes import FlightMode
from sim_bridge.personas.base import Setpoint


class _Recorder:
    """Stands in for a link's socket and transport: keeps what would be sent."""

    def __init__(self, tag: tuple[int, str], out: list[tuple[Any, ...]]) -> None:
        self.tag, self.out = tag, out

    def sendto(self, buf: bytes, addr: Any) -> None:
        self.out.append((self.tag, addr, bytes(buf)))

    def is_closing(self) -> bool:
        return False

    def get_write_buffer_size(self) -> int:
        return 0


def _unbound(local: tuple[str, int]) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    return sock


def _setpoint(i: int, k: int) -> Setpoint:
    if i % 2:
        return Setpoint(None, (3.0 * (i % 3 - 1), 2.0, -0.5 if k < 900 else 0.8), None, 0.3, 1)
    return Setpoint((10.0 + i, -5.0, -12.0), None, 1.0, None, 1)


async def frames(steps: int, realism: bool) -> list[tuple[Any, ...]]:
    """Every frame of the scripted flight, in send order."""
    cfg = FleetConfig(
        vehicles=12, persona="px4", personas={1: "ardupilot", 5: "ardupilot", 8: "ardupilot"},
        ready_after=0.5, tap={"capacity": 0}, noise_pos=0.05, noise_vel=0.02,
        realism={"enabled": realism},
        ports={"bind": "127.0.0.1", "host": "127.0.0.2", "api_local": 24500, "api_remote": 24500,
               "gcs_local": 24750, "gcs_remote": 24999},
    )  # fmt: skip
    fleet_mod.bound_socket = _unbound  # nothing bound
    fleet = Fleet(cfg, log=lambda s: None)
    await fleet.start()
    out: list[tuple[Any, ...]] = []
    for v in fleet.vehicles:
        for name, link in v.links.items():
            rec = _Recorder((v.index, name), out)
            link.transport = rec  # type: ignore[assignment]
            link.sock = rec  # type: ignore[assignment]
    for k in range(steps):
        flights = [v.autopilot.flight for v in fleet.vehicles]
        if k == 60:
            for i, f in enumerate(flights):
                f.arm(True, "script")
                f.takeoff_alt = 8.0 + i
                f.set_mode(FlightMode.TAKEOFF, "script")
        if k == 600:
            for f in flights[::2]:
                if f.persona.name == "px4":
                    f.set_mode(FlightMode.OFFBOARD, "script")
        if k >= 600 and k % 5 == 0:
            for i, f in enumerate(flights):
                f.take_setpoint(_setpoint(i, k), fleet.sim_time())
        if k == 1200:
            for f in flights[:4]:
                f.set_mode(FlightMode.LAND, "script")
        fleet.step()
    await fleet.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--realism", action="store_true", help="the realism model on")
    args = ap.parse_args()
    out = asyncio.run(frames(args.steps, args.realism))
    h = hashlib.sha256()
    for tag, addr, buf in out:
        h.update(repr((tag, addr)).encode())
        h.update(buf)
    print(f"realism={args.realism} frames={len(out)} sha256={h.hexdigest()}")


if __name__ == "__main__":
    main()
