"""The daemon's flight step: its neighbour table turned into the shared vehicle step's
inputs (a batch of one), and the altitude hold.

The offline simulator calls the same vehicle step with the whole swarm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.law import Egos, LawState, Neighbours, RingTarget, distributed_step
from companion.law.params import DistributedParams
from companion.law.types import FloatArray, LawOutput
from companion.mission.path import Path
from companion.mission.progress import Phase, ProgressInputs, advance_progress
from companion.mission.spec import MissionSpec
from companion.neighbours import Entry

ALTITUDE_GAIN = 0.8  # 1/s: vertical speed per metre of altitude error


def altitude_hold(pos: FloatArray, altitude: float, climb_speed: float) -> float:
    """Vertical velocity (NED, m/s) toward ``altitude`` above the swarm origin."""
    error = altitude + float(pos[2])  # > 0: below the target
    return float(np.clip(-ALTITUDE_GAIN * error, -climb_speed, climb_speed))


@dataclass(frozen=True)
class FlightMemory:
    """What one vehicle carries from tick to tick."""

    law: LawState
    phase: int
    s: float
    centre_speed: float

    @classmethod
    def initial(cls) -> FlightMemory:
        return cls(LawState.initial(1), int(Phase.FORM), 0.0, 0.0)

    @property
    def formed(self) -> bool:
        return bool(self.law.formed[0])


@dataclass(frozen=True)
class FlightStep:
    velocity: tuple[float, float]  # horizontal command, swarm frame
    memory: FlightMemory
    law: LawOutput


def flight_step(
    pos: FloatArray,
    base_velocity: FloatArray,
    vehicle: int,
    nbrs: Neighbours,
    entries: list[Entry],
    now: float,
    n_live: int,
    memory: FlightMemory,
    path: Path,
    mission: MissionSpec,
    params: DistributedParams,
    dt: float,
) -> FlightStep:
    """One vehicle's law and progress for this tick."""
    centre = path.point(np.array([memory.s]))
    centre_vel = path.tangent(np.array([memory.s])) * memory.centre_speed
    out = distributed_step(
        Egos(pos[None, :2], base_velocity[None, :], np.array([vehicle])), nbrs,
        RingTarget(centre, centre_vel, np.array([n_live])), memory.law, params, dt,
    )  # fmt: skip
    ids = [e.msg.vehicle for e in entries]
    index = {v: i for i, v in enumerate(ids)}

    def row(values: list[float] | list[int] | list[bool], dtype: type) -> np.ndarray:
        return np.array([values], dtype=dtype).reshape(1, -1)

    phase, s, speed = advance_progress(
        ProgressInputs(
            phase=np.array([memory.phase]), s=np.array([memory.s]),
            speed=np.array([memory.centre_speed]), formed=out.state.formed,
            nbr_phase=row([e.msg.phase for e in entries], np.int64),
            nbr_s=row([e.msg.s for e in entries], float),
            nbr_speed=row([e.msg.speed for e in entries], float),
            nbr_age=row([now - e.received for e in entries], float),
            nbr_formed=row([e.msg.formed for e in entries], bool),
            nbr_valid=np.ones((1, len(entries)), dtype=bool),
            pred=np.array([index.get(int(out.pred_id[0]), -1)]),
            succ=np.array([index.get(int(out.succ_id[0]), -1)]),
        ),
        mission.transit_speed, mission.transit_accel, dt, path.length,
    )  # fmt: skip
    new = FlightMemory(out.state, int(phase[0]), float(s[0]), float(speed[0]))
    return FlightStep((float(out.velocity[0, 0]), float(out.velocity[0, 1])), new, out)
