"""Fault injection: switch a fault on or off for a vehicle (from config or at run time)."""

from __future__ import annotations

from typing import TYPE_CHECKING, get_args

from sim_bridge.config import FaultKind

if TYPE_CHECKING:
    from sim_bridge.fleet import SimVehicle

KINDS: tuple[str, ...] = get_args(FaultKind)


def apply_fault(vehicle: SimVehicle, kind: str, on: bool, value: float | None, now: float) -> None:
    """Set one fault. ``value``: loss probability or latency in seconds where it applies."""
    ap = vehicle.autopilot
    if kind == "link_loss":
        vehicle.link_faults.loss = (value if value is not None else 1.0) if on else 0.0
    elif kind == "link_latency":
        vehicle.link_faults.latency = (value if value is not None else 0.5) if on else 0.0
    elif kind == "telemetry_freeze":
        ap.faults.telemetry_frozen = on
    elif kind == "gps_loss":
        ap.faults.gps_lost = on
    elif kind == "battery_low":
        ap.faults.battery_low = on
    elif kind == "motor_failure":
        ap.faults.motor_failed = on
    elif kind == "reboot":
        if on:
            ap.reboot(now)
    else:
        raise ValueError(f"unknown fault {kind!r}; expected one of {', '.join(KINDS)}")
    ap.counters[f"fault_{kind}_{'on' if on else 'off'}"] += 1
