"""What a real autopilot adds to a clean flight: take-off drift and velocity tracking error.

Pure and seeded (one generator per vehicle): :class:`Disturbance` is stepped with the
physics and gives two horizontal velocities, NED m/s:

* ``drift``: a slow sideways wander from lift-off, the vehicle displaced about
  ``takeoff_drift`` m after ``drift_time`` s, in a heading that sways a little. The
  autopilot does not fight it (its hold point moves along), as PX4 SIH was measured to
  end a take-off 2.1–2.6 m from where it started.
* ``noise``: the velocity tracking error, first-order filtered white noise (an
  Ornstein–Uhlenbeck process) with standard deviation ``tracking_noise`` and correlation
  time ``noise_tau``, added to whatever velocity the autopilot is tracking while in the air.

The numbers are the persona's (:attr:`sim_bridge.personas.base.Persona.realism`); the
fleet file switches them on and may override them (``realism:`` in docs/sim_bridge.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sim_bridge.config import Realism

ZERO = np.zeros(3)


@dataclass(frozen=True)
class RealismNumbers:
    takeoff_drift: float = 0.0  # m sideways by the end of a take-off
    drift_time: float = 5.0  # s from lift-off the wander lasts
    tracking_noise: float = 0.0  # m/s, std of the velocity tracking error per axis
    noise_tau: float = 1.0  # s, correlation time of the tracking error


def realism_numbers(cfg: Realism, persona: RealismNumbers) -> RealismNumbers | None:
    """The persona's numbers with the fleet file's overrides; None when switched off."""
    if not cfg.enabled:
        return None
    given = {
        k: v
        for k in ("takeoff_drift", "drift_time", "tracking_noise", "noise_tau")
        if (v := getattr(cfg, k)) is not None
    }
    return replace(persona, **given)


class Disturbance:
    """One vehicle's take-off wander and tracking error (deterministic for a seed)."""

    def __init__(self, numbers: RealismNumbers, seed: int, sysid: int) -> None:
        self.numbers = numbers
        self.rng = np.random.default_rng([seed, sysid, 0x5EA1])
        self.noise = np.zeros(3)
        self.drift = np.zeros(3)
        self._since = math.inf  # s since lift-off (inf: no take-off under way)
        self._heading = 0.0
        self._magnitude = 0.0
        self._sway = (0.0, 0.0, 1.0)  # amplitude rad, phase rad, period s

    def lift_off(self) -> None:
        """A take-off begins: a new heading, size and sway for its wander."""
        n, rng = self.numbers, self.rng
        self._since = 0.0
        self._heading = float(rng.uniform(-math.pi, math.pi))
        self._magnitude = n.takeoff_drift * float(rng.uniform(0.85, 1.15))
        self._sway = (
            float(rng.uniform(0.0, 0.5)),
            float(rng.uniform(-math.pi, math.pi)),
            float(rng.uniform(0.5, 1.5)) * n.drift_time,
        )

    def step(self, dt: float, in_air: bool) -> None:
        """Advance both by ``dt`` s; on the ground they are zero."""
        n = self.numbers
        if not in_air:
            self.noise[:] = 0.0
            self.drift[:] = 0.0
            self._since = math.inf
            return
        if n.tracking_noise > 0:
            a = math.exp(-dt / n.noise_tau)
            kick = self.rng.normal(0.0, n.tracking_noise * math.sqrt(1.0 - a * a), 2)
            self.noise[:2] = a * self.noise[:2] + kick
        self.drift[:] = 0.0
        if self._since < n.drift_time and self._magnitude > 0:
            u = self._since / n.drift_time
            speed = self._magnitude * 6.0 * u * (1.0 - u) / n.drift_time  # d/dt smoothstep
            amp, phase, period = self._sway
            heading = self._heading + amp * math.sin(2 * math.pi * self._since / period + phase)
            self.drift[:2] = speed * math.cos(heading), speed * math.sin(heading)
        self._since += dt
