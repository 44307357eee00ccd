"""Batched inputs and outputs of the control law.

A batch holds B ego vehicles, each with its own view of K neighbour slots. The daemon
calls the law with B = 1; the offline simulator with B = N, each ego seeing the swarm as
its own (delayed, lossy) messages show it. Both run the same code.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
Int8Array = NDArray[np.int8]


@dataclass(frozen=True)
class Egos:
    """The vehicles the law computes for: positions and velocities (B, 2), ids (B,).

    ``vel`` is where the acceleration limit starts from: the velocity last commanded (a
    slew limit on the setpoint), or the measured velocity when nothing was commanded just
    now. Starting from the measured velocity of an autopilot that tracks with a lag τ
    would cap the real acceleration at a_max·dt/τ (0.5 m/s² for 3 m/s², 20 Hz, 0.3 s).
    ``excused`` (B,) marks an ego an obstacle is deflecting: the formed test leaves its own
    radius and spacing out (None: none is).
    """

    pos: FloatArray
    vel: FloatArray
    ids: IntArray
    excused: BoolArray | None = None


@dataclass(frozen=True)
class Neighbours:
    """What each ego has heard: (B, K, 2) positions and velocities, (B, K) ids and mask.

    ``valid`` marks slots holding a fresh state; the law also drops any slot that is out of
    communication range or holds a non-finite number. ``age`` (B, K) is how old each state
    is, in seconds (positions already extrapolated by the caller); the separation guard
    widens its margin by how far the neighbour may have strayed since. None means fresh.
    ``slot`` (B, K) is the bearing of each neighbour's own slot about the centre, as it
    published it (NaN or None: not known); the law relays it under partial hearing.
    ``excused`` (B, K) marks neighbours an obstacle is deflecting: the formed test leaves
    their radius and spacing out, as if unheard (None: none is).
    """

    pos: FloatArray
    vel: FloatArray
    ids: IntArray
    valid: BoolArray
    age: FloatArray | None = None
    slot: FloatArray | None = None
    excused: BoolArray | None = None


@dataclass(frozen=True)
class RingTarget:
    """The circle each ego forms on: centre and its velocity (B, 2), live count (B,), and
    its radius (B,) where it differs from the parameters' (None or NaN: theirs)."""

    centre: FloatArray
    centre_vel: FloatArray
    n_live: IntArray
    radius: FloatArray | None = None


@dataclass(frozen=True)
class LawState:
    """What the law carries between ticks: the α/β modes and the formed flag (B,), and
    ``noise`` (B, 2): the mean squares of the formed test's two errors (worst radius error
    in the view, m; worst relative gap error) measured while formed, from which the test
    sets how good a ring must look to count as formed again."""

    alpha: Int8Array
    beta: Int8Array
    formed: BoolArray
    noise: FloatArray

    @classmethod
    def initial(cls, batch: int) -> LawState:
        """Balanced α, guidance-dominant β, not formed."""
        return cls(
            alpha=np.zeros(batch, dtype=np.int8),
            beta=np.ones(batch, dtype=np.int8),
            formed=np.zeros(batch, dtype=bool),
            noise=np.zeros((batch, 2)),
        )

    def select(self, index: IntArray | BoolArray) -> LawState:
        """The state of a subset of egos."""
        return replace(
            self,
            alpha=self.alpha[index],
            beta=self.beta[index],
            formed=self.formed[index],
            noise=self.noise[index],
        )


@dataclass(frozen=True)
class LawOutput:
    """Velocity command (B, 2) and what went into it, for logs and metrics."""

    velocity: FloatArray
    state: LawState
    slot: FloatArray  # (B, 2) the ego's target slot on the ring
    radial_error: FloatArray  # (B,) |distance to centre − R| in metres
    gap_error: FloatArray  # (B,) worst relative angular-gap error in the view (NaN if none)
    n_used: IntArray  # (B,) neighbours used (heard, fresh, in range)
    pred_id: IntArray  # (B,) angular predecessor's id, −1 if none
    succ_id: IntArray  # (B,) angular successor's id, −1 if none
    guard_active: BoolArray  # (B,) the separation guard changed the command
