"""Faults: what is injected into a vehicle, switching it on and off, and the schedule.

The one home of fault state: the flight behaviour reads :class:`Faults`, the links read
:class:`LinkFaults`, and :func:`apply_fault` (from the fleet's schedule, the control port
or a test) is the only writer.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Protocol, get_args

from sim_bridge.config import FaultKind, FaultSpec

KINDS: tuple[str, ...] = get_args(FaultKind)


@dataclass
class LinkFaults:
    """Loss probability and added one-way latency (s), applied both ways on every link."""

    loss: float = 0.0
    latency: float = 0.0


@dataclass
class Faults:
    """Faults injected into one vehicle."""

    telemetry_frozen: bool = False
    gps_lost: bool = False
    motor_failed: bool = False
    battery_low: bool = False
    link: LinkFaults = field(default_factory=LinkFaults)


class Faultable(Protocol):
    """What a fault acts on: an autopilot's fault state, counters and reboot."""

    faults: Faults
    counters: Counter[str]

    def reboot(self, now: float) -> None: ...


def apply_fault(target: Faultable, kind: str, on: bool, value: float | None, now: float) -> None:
    """Set one fault. ``value``: loss probability or latency in seconds where it applies."""
    f = target.faults
    if kind == "link_loss":
        f.link.loss = (value if value is not None else 1.0) if on else 0.0
    elif kind == "link_latency":
        f.link.latency = (value if value is not None else 0.5) if on else 0.0
    elif kind == "telemetry_freeze":
        f.telemetry_frozen = on
    elif kind == "gps_loss":
        f.gps_lost = on
    elif kind == "battery_low":
        f.battery_low = on
    elif kind == "motor_failure":
        f.motor_failed = on
    elif kind == "reboot":
        if on:
            target.reboot(now)
    else:
        raise ValueError(f"unknown fault {kind!r}; expected one of {', '.join(KINDS)}")
    target.counters[f"fault_{kind}_{'on' if on else 'off'}"] += 1


@dataclass(frozen=True)
class Switch:
    """One scheduled change: fault ``kind`` of vehicle index ``vehicle`` on or off."""

    vehicle: int
    kind: str
    on: bool
    value: float | None


class FaultSchedule:
    """The fleet file's faults: each switched on at ``at``, off after ``duration``."""

    def __init__(self, specs: Iterable[FaultSpec]) -> None:
        self._pending = sorted(specs, key=lambda f: f.at)
        self._clearing: list[tuple[float, int, str]] = []

    def due(self, now: float) -> list[Switch]:
        """The switches due at ``now``, in order: those going on, then those going off."""
        out = []
        while self._pending and self._pending[0].at <= now:
            f = self._pending.pop(0)
            out.append(Switch(f.vehicle, f.kind, True, f.value))
            if f.duration is not None:
                self._clearing.append((now + f.duration, f.vehicle, f.kind))
        for item in [c for c in self._clearing if c[0] <= now]:
            self._clearing.remove(item)
            out.append(Switch(item[1], item[2], False, None))
        return out
