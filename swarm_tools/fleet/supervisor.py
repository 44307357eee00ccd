"""Restarts of companions that end in flight: back-off, a limit per window, giving up.

Pure bookkeeping on the launcher's monotonic clock (the launcher does the restarting), so
the policy is testable without processes. The rules are a service manager's
(``Restart=on-failure`` with growing ``RestartSec`` and a start limit): see
:class:`swarm_tools.fleet.config.RestartPolicy`.
"""

from __future__ import annotations

import signal
from dataclasses import dataclass
from typing import Literal

from swarm_tools.fleet.config import RestartPolicy

FaultKind = Literal["died", "restarted", "gave_up"]


@dataclass(frozen=True)
class Fault:
    """One event of a vehicle's companion process, at launcher time ``t`` (monotonic s)."""

    t: float
    vehicle: int
    kind: FaultKind
    detail: str

    def line(self) -> str:
        return f"companion{self.vehicle} {self.kind.replace('_', ' ')}: {self.detail}"


def describe_exit(code: int) -> str:
    """``exit code 1`` or ``killed by SIGKILL (-9)``, from a Popen return code."""
    if code >= 0:
        return f"exit code {code}"
    try:
        return f"killed by {signal.Signals(-code).name} ({code})"
    except ValueError:
        return f"killed by signal {-code}"


class Supervisor:
    """Decides, for each companion that ends, whether and when it is restarted."""

    def __init__(self, policy: RestartPolicy) -> None:
        self.policy = policy
        self.gave_up: set[int] = set()
        self._restarts: dict[int, list[float]] = {}  # when each restart happened
        self._due: dict[int, float] = {}  # vehicle -> when to restart it

    def pending(self, vehicle: int) -> bool:
        """Ended and waiting for its restart."""
        return vehicle in self._due

    def handled(self, vehicle: int) -> bool:
        """Its end is already known (waiting for a restart, or given up)."""
        return vehicle in self._due or vehicle in self.gave_up

    def ended(self, vehicle: int, code: int, now: float) -> list[Fault]:
        """Companion ``vehicle`` ended with ``code``: a 'died' event, and 'gave_up' if it
        will not be restarted."""
        p = self.policy
        recent = [t for t in self._restarts.get(vehicle, []) if now - t < p.window]
        self._restarts[vehicle] = recent
        how = describe_exit(code)
        if not p.restarts(code):
            self.gave_up.add(vehicle)
            return [
                Fault(now, vehicle, "died", how),
                Fault(now, vehicle, "gave_up", f"restart policy '{p.policy}' does not restart it"),
            ]
        if len(recent) >= p.max:
            self.gave_up.add(vehicle)
            return [
                Fault(now, vehicle, "died", how),
                Fault(now, vehicle, "gave_up", f"{len(recent)} restarts within {p.window:g} s"),
            ]
        delay = min(p.delay * 2.0 ** len(recent), p.max_delay)
        self._due[vehicle] = now + delay
        return [Fault(now, vehicle, "died", f"{how}; restart in {delay:g} s")]

    def due(self, now: float) -> list[int]:
        """Vehicles whose restart is due now (each returned once)."""
        ready = sorted(v for v, t in self._due.items() if t <= now)
        for v in ready:
            del self._due[v]
        return ready

    def restarted(self, vehicle: int, now: float) -> Fault:
        """Record that ``vehicle``'s companion was started again."""
        self._restarts.setdefault(vehicle, []).append(now)
        k = len(self._restarts[vehicle])
        return Fault(
            now, vehicle, "restarted",
            f"restart {k} of at most {self.policy.max} within {self.policy.window:g} s",
        )  # fmt: skip
