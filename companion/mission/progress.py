"""Progress along the path, agreed from neighbour messages only.

Each vehicle carries its own phase and arc length ``s`` along the path, and publishes both.
Per tick it adopts the largest ``s`` it hears from vehicles in the same or a later phase
(so the swarm moves as one), and advances ``s`` at the transit speed while its
neighbourhood is formed: itself and both angular neighbours report formed. The first
formation around the first path point is reached the same way: a vehicle starts transit
when its neighbourhood is formed, or when it hears that a neighbour already has.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


class Phase(IntEnum):
    """Mission phase of one vehicle's law (the daemon adds its own outer states)."""

    FORM = 0
    TRANSIT = 1
    ARRIVED = 2


@dataclass(frozen=True)
class ProgressInputs:
    """Per ego (B,) and per heard neighbour (B, K): what progress depends on."""

    phase: IntArray
    s: FloatArray
    formed: BoolArray
    nbr_phase: IntArray
    nbr_s: FloatArray
    nbr_formed: BoolArray
    nbr_valid: BoolArray
    pred: IntArray  # index into K of the angular predecessor, −1 if none
    succ: IntArray


def advance_progress(
    inp: ProgressInputs, transit_speed: float, dt: float, path_length: float
) -> tuple[IntArray, FloatArray, BoolArray]:
    """Next (phase, s, advancing) per ego; ``advancing`` is whether the centre moves."""
    B, K = inp.nbr_valid.shape
    rows = np.arange(B)

    def nbr_formed(idx: IntArray) -> BoolArray:
        ok = idx >= 0
        return np.where(ok, inp.nbr_formed[rows, np.maximum(idx, 0)], True)

    have_nbr = (inp.pred >= 0) | (inp.succ >= 0)
    hood_formed = inp.formed & have_nbr & nbr_formed(inp.pred) & nbr_formed(inp.succ)
    heard_transit = (inp.nbr_valid & (inp.nbr_phase >= Phase.TRANSIT)).any(axis=1)
    phase = inp.phase.copy()
    phase = np.where((phase == Phase.FORM) & (hood_formed | heard_transit), Phase.TRANSIT, phase)

    moving = phase >= Phase.TRANSIT
    heard_s = np.where(inp.nbr_valid & (inp.nbr_phase >= Phase.TRANSIT), inp.nbr_s, -np.inf)
    s = np.where(moving, np.maximum(inp.s, heard_s.max(axis=1, initial=-np.inf)), inp.s)
    advancing = moving & hood_formed & (s < path_length)
    s = np.minimum(np.where(advancing, s + transit_speed * dt, s), path_length)
    phase = np.where(moving & (s >= path_length), Phase.ARRIVED, phase)
    advancing &= phase != Phase.ARRIVED
    return phase.astype(np.int64), s, advancing
