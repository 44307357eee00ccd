"""The compiled law's typed arguments: parameters, inputs and outputs as NamedTuples.

Numba compiles a NamedTuple of floats into a struct whose fields are read by name, so the
kernel cannot read a parameter from the wrong slot; NamedTuples of arrays carry the
batched inputs and the output buffers the kernel fills. :func:`kernel_params` is built
once per :class:`DistributedParams` object.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from companion.law.params import DistributedParams
from companion.law.types import Egos, LawOutput, LawState, Neighbours, RingTarget

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
Int8Array = NDArray[np.int8]


class KernelParams(NamedTuple):
    """:class:`DistributedParams` as the kernel reads them (gains derived, no None)."""

    radius: float
    comm_range: float
    v_max: float
    a_max: float  # inf: no limit
    safety_distance: float
    guidance_gain: float
    topology_gain: float
    repulsion_gain: float
    repulsion_influence: float
    threshold_fraction: float
    hysteresis_release: float
    formed_radius_tol: float
    formed_gap_tol: float
    formed_radius_floor: float
    formed_release: float
    range_tolerance: float


class TickInputs(NamedTuple):
    """One batch of B egos with K neighbour slots each, contiguous and of the kernel's dtypes."""

    ego_pos: FloatArray  # (B, 2)
    ego_vel: FloatArray  # (B, 2) where the acceleration limit starts from
    ego_id: IntArray  # (B,)
    nbr_pos: FloatArray  # (B, K, 2)
    nbr_vel: FloatArray  # (B, K, 2)
    nbr_id: IntArray  # (B, K)
    nbr_valid: BoolArray  # (B, K)
    nbr_age: FloatArray  # (B, K) seconds
    centre: FloatArray  # (B, 2)
    centre_vel: FloatArray  # (B, 2)
    n_live: IntArray  # (B,)
    alpha: Int8Array  # (B,) modes carried from the last tick
    beta: Int8Array
    formed: BoolArray


class TickOutputs(NamedTuple):
    """Buffers the kernel fills, one row per ego (see :class:`LawOutput`)."""

    vel: FloatArray  # (B, 2)
    alpha: Int8Array
    beta: Int8Array
    formed: BoolArray
    slot: FloatArray  # (B, 2)
    radial: FloatArray
    gap: FloatArray
    used: IntArray
    pred: IntArray  # neighbour ids, −1 if none
    succ: IntArray
    guard: BoolArray


def kernel_params(params: DistributedParams) -> KernelParams:
    """The kernel's parameters from the validated model."""
    return KernelParams(
        radius=params.radius,
        comm_range=params.comm_range,
        v_max=params.v_max,
        a_max=math.inf if params.a_max is None else params.a_max,
        safety_distance=params.safety_distance,
        guidance_gain=params.guidance_gain,
        topology_gain=params.topology_gain,
        repulsion_gain=params.repulsion_gain,
        repulsion_influence=params.repulsion_influence,
        threshold_fraction=params.threshold_fraction,
        hysteresis_release=params.hysteresis_release,
        formed_radius_tol=params.formed_radius_tol,
        formed_gap_tol=params.formed_gap_tol,
        formed_radius_floor=params.formed_radius_floor,
        formed_release=params.formed_release,
        range_tolerance=params.range_tolerance,
    )


_CACHE: dict[int, tuple[DistributedParams, tuple[float, ...]]] = {}


def cached_kernel_params(params: DistributedParams) -> tuple[float, ...]:
    """:func:`kernel_params` as the plain tuple the compiled entry takes, built once per
    parameter object (the law runs at 20 Hz)."""
    hit = _CACHE.get(id(params))
    if hit is None or hit[0] is not params:
        hit = (params, tuple(kernel_params(params)))
        _CACHE.clear()
        _CACHE[id(params)] = hit
    return hit[1]


def _f64(a: np.ndarray) -> FloatArray:
    return np.ascontiguousarray(a, dtype=np.float64)


def tick_inputs(egos: Egos, nbrs: Neighbours, target: RingTarget, state: LawState) -> TickInputs:
    """The law's dataclasses as the kernel's contiguous arrays (no copy when already so)."""
    return TickInputs(
        ego_pos=_f64(egos.pos),
        ego_vel=_f64(egos.vel),
        ego_id=np.ascontiguousarray(egos.ids, dtype=np.int64),
        nbr_pos=_f64(nbrs.pos),
        nbr_vel=_f64(nbrs.vel),
        nbr_id=np.ascontiguousarray(nbrs.ids, dtype=np.int64),
        nbr_valid=np.ascontiguousarray(nbrs.valid, dtype=np.bool_),
        nbr_age=np.zeros(nbrs.valid.shape) if nbrs.age is None else _f64(nbrs.age),
        centre=_f64(target.centre),
        centre_vel=_f64(target.centre_vel),
        n_live=np.ascontiguousarray(target.n_live, dtype=np.int64),
        alpha=np.ascontiguousarray(state.alpha, dtype=np.int8),
        beta=np.ascontiguousarray(state.beta, dtype=np.int8),
        formed=np.ascontiguousarray(state.formed, dtype=np.bool_),
    )


def tick_outputs(batch: int) -> TickOutputs:
    """Fresh output buffers for ``batch`` egos."""
    return TickOutputs(
        vel=np.empty((batch, 2)),
        alpha=np.empty(batch, dtype=np.int8),
        beta=np.empty(batch, dtype=np.int8),
        formed=np.empty(batch, dtype=np.bool_),
        slot=np.empty((batch, 2)),
        radial=np.empty(batch),
        gap=np.empty(batch),
        used=np.empty(batch, dtype=np.int64),
        pred=np.empty(batch, dtype=np.int64),
        succ=np.empty(batch, dtype=np.int64),
        guard=np.empty(batch, dtype=np.bool_),
    )


def law_output(out: TickOutputs) -> LawOutput:
    """The filled buffers as the law's result."""
    return LawOutput(
        velocity=out.vel,
        state=LawState(alpha=out.alpha, beta=out.beta, formed=out.formed),
        slot=out.slot,
        radial_error=out.radial,
        gap_error=out.gap,
        n_used=out.used,
        pred_id=out.pred,
        succ_id=out.succ,
        guard_active=out.guard,
    )
