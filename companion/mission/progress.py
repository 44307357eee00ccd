"""Progress along the path, agreed from neighbour messages only.

Each vehicle carries its own phase, arc length ``s`` along the path and centre speed, and
publishes phase, ``s`` and that speed. Per tick it moves its own ``s`` on at a speed that
ramps toward the transit speed, at a bounded acceleration, while its neighbourhood is
formed (itself and both angular neighbours report formed) and back toward zero (or a
given pace, the leader in leader mode) while it is not, so the centre never jumps; then
it adopts the ``s`` of the vehicle furthest ahead, extrapolated over its age
(:mod:`companion.mission.vehicle_step` defines that age) at the least speed it can have
now (its heard speed less ``transit_accel`` × age: it may have braked since, as we do),
together with that speed (so the swarm moves as one, and every vehicle's feed-forward is
the speed its centre really moves at). Carried at the heard speed itself, a stale speed
always lay ahead of everyone's own braking and the centre never slowed (docs/law.md,
"Mission progress").
Extrapolating, instead of stepping on from what is heard, keeps vehicles that tick
out of phase from relaying one another's steps: ten companions each adding a step to
the last one heard would otherwise move the centre ten times too fast. A vehicle starts
transit when its neighbourhood is formed around the
first path point, or when it hears that a neighbour already has.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from companion.law.progress_one import advance_one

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
    speed: FloatArray  # the centre's speed along the path, m/s
    formed: BoolArray
    nbr_phase: IntArray
    nbr_s: FloatArray
    nbr_speed: FloatArray
    # Seconds over which each heard s is extrapolated: from the instant it stands for to the
    # instant the computed s stands for (see companion.mission.vehicle_step).
    nbr_age: FloatArray
    nbr_formed: BoolArray
    nbr_valid: BoolArray
    pred: IntArray  # index into K of the angular predecessor, −1 if none
    succ: IntArray
    # In transit, the target speed ÷ transit speed while the neighbourhood is not formed
    # (B,); None: 0, the centre stops until it is (leader mode: companion.mission.leader).
    pace: FloatArray | None = None


def advance_progress(
    inp: ProgressInputs, transit_speed: float, transit_accel: float, dt: float, path_length: float
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Next (phase, s, centre speed) per ego (one ego, a daemon's: :func:`_advance_one`)."""
    B = inp.nbr_valid.shape[0]
    if B == 1 and transit_accel > 0.0:
        return _advance_one(inp, transit_speed, transit_accel, dt, path_length)
    rows = np.arange(B)

    def nbr_formed(idx: IntArray) -> BoolArray:
        if inp.nbr_formed.shape[1] == 0:  # nobody heard: nothing to ask
            return np.ones(B, dtype=bool)
        ok = idx >= 0
        return np.where(ok, inp.nbr_formed[rows, np.maximum(idx, 0)], True)

    have_nbr = (inp.pred >= 0) | (inp.succ >= 0)
    hood_formed = inp.formed & have_nbr & nbr_formed(inp.pred) & nbr_formed(inp.succ)
    in_transit = inp.nbr_valid & (inp.nbr_phase >= Phase.TRANSIT)
    phase = inp.phase.copy()
    phase = np.where(
        (phase == Phase.FORM) & (hood_formed | in_transit.any(axis=1)), Phase.TRANSIT, phase
    )
    moving = phase >= Phase.TRANSIT
    # Brake so as to stop at the end of the path, not overshoot it: v ≤ √(2·a·distance left).
    braking = np.sqrt(2.0 * transit_accel * np.maximum(path_length - inp.s, 0.0))
    pace = np.zeros(B) if inp.pace is None else inp.pace
    want = np.minimum(transit_speed * np.where(hood_formed, 1.0, pace), braking)
    want = np.where(moving, want, 0.0)
    step = np.clip(want - inp.speed, -transit_accel * dt, transit_accel * dt)
    speed = np.where(moving, np.maximum(inp.speed + step, 0.0), 0.0)
    s = np.where(moving, inp.s + speed * dt, inp.s)
    if inp.nbr_s.shape[1]:
        # A heard speed is the sender's decision ``nbr_age`` ago; it may have braked since
        # (at most transit_accel, as we do). Carried at that speed, everyone's stale speed
        # lies ahead of everyone's own braking and the centre never slows: read each at
        # the least it can be now, as our own step would move it.
        age = np.maximum(inp.nbr_age, 0.0)
        least = np.maximum(inp.nbr_speed - transit_accel * age, 0.0)
        # The least distance it can have gone since: braking from its heard speed.
        gone = 0.5 * (inp.nbr_speed + least) * np.minimum(age, inp.nbr_speed / transit_accel)
        heard = np.where(in_transit, inp.nbr_s + gone, -np.inf)
        lead = np.argmax(heard, axis=1)
        ahead = moving & (heard[rows, lead] > s)
        s = np.where(ahead, heard[rows, lead], s)
        speed = np.where(ahead, np.maximum(least[rows, lead], speed), speed)
    s = np.minimum(s, path_length)
    arrived = moving & (s >= path_length - 1e-3)
    phase = np.where(arrived, Phase.ARRIVED, phase)
    speed = np.where(arrived, 0.0, speed)
    return phase.astype(np.int64), s, speed


def _advance_one(
    inp: ProgressInputs, transit_speed: float, transit_accel: float, dt: float, path_length: float
) -> tuple[IntArray, FloatArray, FloatArray]:
    """:func:`advance_progress` for one ego, compiled
    (:func:`companion.law.progress_one.advance_one`): the same operations in the same order,
    so the same results (tests/unit/test_progress_one.py), without the per-call cost of some
    forty numpy calls on arrays of one. ``transit_accel`` > 0. The arrays cross as the
    kernel's dtypes, contiguous (the types it was compiled for at warm-up)."""
    phase, s, speed = advance_one(
        int(inp.phase[0]), float(inp.s[0]), float(inp.speed[0]), bool(inp.formed[0]),
        int(inp.pred[0]), int(inp.succ[0]), _asc(inp.nbr_formed, np.bool_),
        _asc(inp.nbr_valid, np.bool_), _asc(inp.nbr_phase, np.int64),
        _asc(inp.nbr_s, np.float64), _asc(inp.nbr_speed, np.float64),
        _asc(inp.nbr_age, np.float64), 0.0 if inp.pace is None else float(inp.pace[0]),
        float(transit_speed), float(transit_accel), float(dt), float(path_length),
        _FORM, _TRANSIT, _ARRIVED,
    )  # fmt: skip
    return np.array([phase], dtype=np.int64), np.array([s]), np.array([speed])


_asc = np.ascontiguousarray
_FORM, _TRANSIT, _ARRIVED = int(Phase.FORM), int(Phase.TRANSIT), int(Phase.ARRIVED)
