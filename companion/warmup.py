"""Load, or compile once, every compiled kernel a flying tick calls: the law's, one ego's
progress and the safety filter's. The daemon does it before its loop; ``swarm warmup`` does
it at install time (``make``, a deployment step), so that a fresh install's first daemon
start finds the disk cache filled (:mod:`companion.law.jit`) and ticks within seconds."""

from __future__ import annotations

import argparse
import time

import numpy as np

from companion.config import CompanionConfig
from companion.law.distributed import compile_law
from companion.mission.progress import ProgressInputs, advance_progress
from companion.safety import OwnState, SafetyFilter
from swarm_common.config import load_model


def warm_up(cfg: CompanionConfig) -> float:
    """Run the law once, one ego's progress once and the safety filter once (one
    neighbour); returns the seconds it took (a cold cache: tens of seconds; a warm one:
    well under one)."""
    start = time.monotonic()
    dt = 1.0 / cfg.rate_hz
    compile_law(cfg.law, dt)
    one = np.zeros((1, 1))
    advance_progress(
        ProgressInputs(
            phase=np.zeros(1, dtype=np.int64), s=np.zeros(1), speed=np.zeros(1),
            formed=np.zeros(1, dtype=bool), nbr_phase=np.zeros((1, 1), dtype=np.int64),
            nbr_s=one, nbr_speed=one, nbr_age=one, nbr_formed=np.zeros((1, 1), dtype=bool),
            nbr_valid=np.ones((1, 1), dtype=bool), pred=np.array([-1]), succ=np.array([-1]),
        ),
        1.0, 1.0, dt, 1.0,
    )  # fmt: skip
    own = OwnState(np.array([0.0, 0.0, -cfg.formation_altitude]), np.zeros(3), 0.0)
    beside = np.array([[2.0 * cfg.safety.safety_distance + 1.0, 0.0, 0.0]])
    SafetyFilter(cfg.safety).filter(np.zeros(3), own, beside, np.zeros(1), True, 0.0, dt)
    return time.monotonic() - start


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="YAML companion file (defaults built in)")


def main(args: argparse.Namespace) -> int:
    """``swarm warmup``: fill the kernel cache, say where and how long it took."""
    from companion.law import jit

    cfg = load_model(args.config, CompanionConfig) if args.config else CompanionConfig()
    seconds = warm_up(cfg)
    print(f"swarm warmup: compiled kernels ready in {seconds:.1f} s ({jit.cache_dir()})")
    return 0
