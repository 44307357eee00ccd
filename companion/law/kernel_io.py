"""The compiled law's typed arguments: parameters, inputs and outputs as NamedTuples.

Numba compiles a NamedTuple of floats into a struct whose fields are read by name, so the
kernel cannot read a parameter from the wrong slot; NamedTuples of arrays carry the
batched inputs and the output buffers the kernel fills. :func:`kernel_params` is built
once per :class:`DistributedParams` object.

They cross into the kernel as plain tuples (numba's dispatcher types a NamedTuple slowly).
The Python side of a one-vehicle tick is as long as the compiled part, so the tuples are
built by straight-line functions compiled from source at import, each field's expression
given by its name (:data:`_INPUTS`, :data:`_OUTPUTS`) and placed in the NamedTuple's
field order: no field order is written twice by hand, and no per-field Python step runs
per call.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, NamedTuple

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
    response_lag: float
    report_age: float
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
    formed_noise_tau: float
    formed_noise_margin: float
    range_tolerance: float


class TickInputs(NamedTuple):
    """One batch of B egos with K neighbour slots each, contiguous and of the kernel's dtypes."""

    ego_pos: FloatArray  # (B, 2)
    ego_vel: FloatArray  # (B, 2) where the acceleration limit starts from
    ego_id: IntArray  # (B,)
    ego_excused: BoolArray  # (B,) an obstacle deflects the ego: out of the formed test
    nbr_pos: FloatArray  # (B, K, 2)
    nbr_vel: FloatArray  # (B, K, 2)
    nbr_id: IntArray  # (B, K)
    nbr_valid: BoolArray  # (B, K)
    nbr_age: FloatArray  # (B, K) seconds
    nbr_slot: FloatArray  # (B, K) each neighbour's published slot bearing, rad (NaN: none)
    nbr_excused: BoolArray  # (B, K) an obstacle deflects it: out of the formed test
    centre: FloatArray  # (B, 2)
    centre_vel: FloatArray  # (B, 2)
    n_live: IntArray  # (B,)
    radius: FloatArray  # (B,) ring radius, NaN: the parameters'
    alpha: Int8Array  # (B,) modes carried from the last tick
    beta: Int8Array
    formed: BoolArray
    noise: FloatArray  # (B, 2)


class TickOutputs(NamedTuple):
    """Buffers the kernel fills, one row per ego: :class:`LawOutput`'s fields by the same
    names, its ``state`` as :class:`LawState`'s fields."""

    velocity: FloatArray  # (B, 2)
    alpha: Int8Array
    beta: Int8Array
    formed: BoolArray
    noise: FloatArray  # (B, 2)
    slot: FloatArray  # (B, 2)
    radial_error: FloatArray
    gap_error: FloatArray
    n_used: IntArray
    pred_id: IntArray  # neighbour ids, −1 if none
    succ_id: IntArray
    guard_active: BoolArray


def kernel_params(params: DistributedParams) -> KernelParams:
    """The kernel's parameters from the validated model."""
    return KernelParams(
        radius=params.radius,
        comm_range=params.comm_range,
        v_max=params.v_max,
        a_max=math.inf if params.a_max is None else params.a_max,
        safety_distance=params.safety_distance,
        response_lag=params.response_lag,
        report_age=params.report_age,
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
        formed_noise_tau=params.formed_noise_tau,
        formed_noise_margin=params.formed_noise_margin,
        range_tolerance=params.range_tolerance,
    )


_LAST: tuple[DistributedParams | None, tuple[float, ...]] = (None, ())


def cached_kernel_params(params: DistributedParams) -> tuple[float, ...]:
    """:func:`kernel_params` as the plain tuple the compiled entry takes, built once per
    parameter object (the law runs at 20 Hz). The object and its tuple are kept as one pair,
    replaced in one assignment."""
    global _LAST
    last = _LAST
    if last[0] is not params:
        last = _LAST = (params, tuple(kernel_params(params)))
    return last[1]


# Each kernel input by field name, from the law's dataclasses: contiguous and of the kernel's
# dtype, the caller's array itself when it already is. Dtypes are positional: numpy parses
# keyword arguments slower than it converts an array.
_INPUTS = {
    "ego_pos": "asc(egos.pos, f8)",
    "ego_vel": "asc(egos.vel, f8)",
    "ego_id": "asc(egos.ids, i8)",
    "ego_excused": "zeros(egos.ids.shape, b1) if egos.excused is None else asc(egos.excused, b1)",
    "nbr_pos": "asc(nbrs.pos, f8)",
    "nbr_vel": "asc(nbrs.vel, f8)",
    "nbr_id": "asc(nbrs.ids, i8)",
    "nbr_valid": "asc(nbrs.valid, b1)",
    "nbr_age": "zeros(nbrs.valid.shape) if nbrs.age is None else asc(nbrs.age, f8)",
    "nbr_slot": "full(nbrs.valid.shape, nan) if nbrs.slot is None else asc(nbrs.slot, f8)",
    "nbr_excused": "zeros(nbrs.valid.shape, b1) if nbrs.excused is None else asc(nbrs.excused, b1)",
    "centre": "asc(target.centre, f8)",
    "centre_vel": "asc(target.centre_vel, f8)",
    "n_live": "asc(target.n_live, i8)",
    "radius": "full(target.n_live.shape, nan) if target.radius is None else asc(target.radius, f8)",
    "alpha": "asc(state.alpha, i1)",
    "beta": "asc(state.beta, i1)",
    "formed": "asc(state.formed, b1)",
    "noise": "asc(state.noise, f8)",
}
# Each output buffer by field name, fresh for every call (a LawOutput's arrays are its own).
_OUTPUTS = {
    "velocity": "empty((batch, 2), f8)",
    "alpha": "empty(batch, i1)",
    "beta": "empty(batch, i1)",
    "formed": "empty(batch, b1)",
    "noise": "empty((batch, 2), f8)",
    "slot": "empty((batch, 2), f8)",
    "radial_error": "empty(batch, f8)",
    "gap_error": "empty(batch, f8)",
    "n_used": "empty(batch, i8)",
    "pred_id": "empty(batch, i8)",
    "succ_id": "empty(batch, i8)",
    "guard_active": "empty(batch, b1)",
}
_NAMESPACE: dict[str, Any] = {
    "asc": np.ascontiguousarray, "empty": np.empty, "zeros": np.zeros,
    "full": np.full, "nan": math.nan,
    "f8": np.float64, "i8": np.int64, "i1": np.int8, "b1": np.bool_,
    "new": object.__new__, "set_attr": object.__setattr__,
    "LawOutput": LawOutput, "LawState": LawState,
}  # fmt: skip


def _define(signature: str, body: str, doc: str) -> Any:
    """A function compiled from source once at import (as :func:`collections.namedtuple`
    does): one straight-line tuple expression, with no per-field Python step at run time."""
    namespace = dict(_NAMESPACE)
    exec(f"def {signature}:\n    {body}\n", namespace)  # source built here, from constants
    func = namespace[signature.partition("(")[0]]
    func.__doc__ = doc
    func.__module__ = __name__
    return func


def _tuple_of(fields: tuple[str, ...], exprs: dict[str, str]) -> str:
    """``exprs`` as one tuple expression in ``fields``' order; every field named once."""
    if set(exprs) != set(fields) or len(exprs) != len(fields):
        raise TypeError(f"fields {sorted(fields)} but expressions for {sorted(exprs)}")
    return "(" + "".join(f"{exprs[name]}, " for name in fields) + ")"


def _law_output_body() -> str:
    """LawOutput and its LawState from the buffers by field name, set as their ``__dict__``
    directly: a frozen dataclass's ``__init__`` sets each field through
    ``object.__setattr__``, which takes twice as long. Refused at import if either class
    does more in its ``__init__`` than set its fields."""
    state_fields = tuple(f.name for f in dataclasses.fields(LawState))
    output_fields = tuple(f.name for f in dataclasses.fields(LawOutput))
    buffers = {name: i for i, name in enumerate(TickOutputs._fields)}
    if set(buffers) != set(state_fields) | (set(output_fields) - {"state"}):
        raise TypeError("TickOutputs must name LawOutput's and LawState's fields")
    for cls in (LawState, LawOutput):
        init = all(f.init for f in dataclasses.fields(cls))
        if not init or hasattr(cls, "__post_init__") or hasattr(cls, "__slots__"):
            raise TypeError(f"{cls.__name__} needs its __init__")

    def fields_of(names: tuple[str, ...]) -> str:
        items = ("'state': s" if n == "state" else f"{n!r}: o[{buffers[n]}]" for n in names)
        return "{" + ", ".join(items) + "}"

    return (
        f"s = new(LawState); set_attr(s, '__dict__', {fields_of(state_fields)}); "
        f"r = new(LawOutput); set_attr(r, '__dict__', {fields_of(output_fields)}); return r"
    )


tick_inputs: Callable[[Egos, Neighbours, RingTarget, LawState], tuple[np.ndarray, ...]] = _define(
    "tick_inputs(egos, nbrs, target, state)",
    "return " + _tuple_of(TickInputs._fields, _INPUTS),
    "The law's dataclasses as the kernel's :class:`TickInputs`, a plain tuple in its field "
    "order (numba types a plain tuple from a cached fingerprint, a NamedTuple slowly).",
)
tick_outputs: Callable[[int], tuple[np.ndarray, ...]] = _define(
    "tick_outputs(batch)",
    "return " + _tuple_of(TickOutputs._fields, _OUTPUTS),
    "Fresh :class:`TickOutputs` buffers for ``batch`` egos, a plain tuple in its field order.",
)
law_output: Callable[[tuple[np.ndarray, ...]], LawOutput] = _define(
    "law_output(o)",
    _law_output_body(),
    "The filled :class:`TickOutputs` buffers (a plain tuple) as the law's result.",
)
