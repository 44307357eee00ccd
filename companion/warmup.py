"""Load, or compile once, every compiled kernel a flying tick calls: the law's and the
safety filter's. The daemon does it before its loop; ``swarm warmup`` does it at install
time (``make``, a deployment step), so that a fresh install's first daemon start finds the
disk cache filled (:mod:`companion.law.jit`) and ticks within seconds."""

from __future__ import annotations

import time

import numpy as np

from companion.config import CompanionConfig
from companion.law.distributed import compile_law
from companion.safety import OwnState, SafetyFilter


def warm_up(cfg: CompanionConfig) -> float:
    """Run the law once and the safety filter once (one neighbour); returns the seconds
    it took (a cold cache: tens of seconds; a warm one: well under one)."""
    start = time.monotonic()
    dt = 1.0 / cfg.rate_hz
    compile_law(cfg.law, dt)
    own = OwnState(np.array([0.0, 0.0, -cfg.formation_altitude]), np.zeros(3), 0.0)
    beside = np.array([[2.0 * cfg.safety.safety_distance + 1.0, 0.0, 0.0]])
    SafetyFilter(cfg.safety).filter(np.zeros(3), own, beside, np.zeros(1), True, 0.0, dt)
    return time.monotonic() - start
