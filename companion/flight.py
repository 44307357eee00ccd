"""The daemon's flight step: its neighbour table as the shared vehicle step's batch of one.

The offline simulator calls the same :func:`~companion.mission.vehicle_step.vehicle_step`
with the whole swarm; see that module for how neighbour ages are read. The daemon
publishes right after it updates, so a heard ``s`` leads its state by one period
(``s_lead = dt``), and a state's age is counted from its receipt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.config import CompanionConfig
from companion.law import Egos
from companion.law.types import FloatArray
from companion.mission.path import Path
from companion.mission.vehicle_step import Heard, Memory, StepResult, Transit, vehicle_step
from companion.neighbours import Entry


def heard_from(entries: list[Entry], now: float) -> Heard:
    """The table's entries as one ego's (1, K) view."""
    k = len(entries)

    def row(values: list, dtype: type, *shape: int) -> np.ndarray:
        return np.array(values, dtype=dtype).reshape(1, k, *shape)

    return Heard(
        pos=row([e.msg.pos[:2] for e in entries], np.float64, 2),
        vel=row([e.msg.vel[:2] for e in entries], np.float64, 2),
        ids=row([e.msg.vehicle for e in entries], np.int64),
        valid=np.ones((1, k), dtype=bool),
        age=np.maximum(0.0, now - row([e.received for e in entries], np.float64)),
        phase=row([e.msg.phase for e in entries], np.int64),
        s=row([e.msg.s for e in entries], np.float64),
        speed=row([e.msg.speed for e in entries], np.float64),
        formed=row([e.msg.formed for e in entries], bool),
    )


@dataclass(frozen=True)
class FlightStep:
    velocity: tuple[float, float]  # horizontal command, swarm frame
    memory: Memory
    result: StepResult


def flight_step(
    cfg: CompanionConfig,
    path: Path,
    vehicle: int,
    pos: FloatArray,
    base_velocity: FloatArray,
    heard: Heard,
    n_live: int,
    memory: Memory,
    dt: float,
) -> FlightStep:
    """One vehicle's law and progress for this tick, among the neighbours ``heard``."""
    out = vehicle_step(
        Egos(pos[None, :2], base_velocity[None, :2], np.array([vehicle])), heard,
        np.array([n_live]), memory,
        Transit(path, cfg.mission.transit_speed, cfg.mission.transit_accel), cfg.law, dt,
        s_lead=dt, extrapolate=cfg.extrapolate,
    )  # fmt: skip
    velocity = (float(out.velocity[0, 0]), float(out.velocity[0, 1]))
    return FlightStep(velocity, out.memory, out)
