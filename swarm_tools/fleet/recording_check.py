"""What ``swarm report`` may believe of a recording folder (:func:`load`'s checks).

A recording is read back from files anyone may have cut short (a recorder killed mid-row,
a full disk), edited or made up. Whatever is wrong with them is one ``ValueError`` naming
the file and the key or column, so the report says "not a usable recording", never a
traceback: before, a sensed.csv cut inside its header raised IndexError, a row of garbage
in events.csv a numpy type error, and a meta value of the wrong type (``radius_m: null``,
a ``final_status`` that was not a mapping) a TypeError from deep inside the metrics.
"""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

MAX_RECORDED_S = 1e6  # s: a recording's times beyond this (about 11 days) are not believed


class _Final(BaseModel):
    """What the report reads of a vehicle's last status (the rest is kept as it is)."""

    model_config = ConfigDict(extra="allow", strict=True)
    phase: int = 0
    overruns: int = 0
    ticks: int = 0
    zenoh_reopens: int = 0
    states_heard: int = Field(0, ge=0)
    states_missed: int = Field(0, ge=0)
    rejects: dict[str, int] = Field(default_factory=dict)


class _Outcome(BaseModel):
    """How the launcher ended the flight."""

    model_config = ConfigDict(extra="allow", strict=True)
    success: bool
    reason: str = Field(max_length=4000)
    interrupted: bool = False


class _Meta(BaseModel):
    """What the report reads of ``meta.json``, each checked when present (one missing is a
    KeyError where it is needed; the rest is kept as it is)."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)
    swarm: str = "?"
    radius_m: float = Field(1.0, gt=0)
    v_max_mps: float = Field(1.0, gt=0)
    comm_range_m: float = Field(1.0, gt=0)
    safety_distance_m: float = Field(0.0, ge=0)
    mission: dict[str, Any] = Field(default_factory=dict)
    thresholds: dict[str, Any] = Field(default_factory=dict)
    ended_t: float | None = Field(None, ge=0, le=MAX_RECORDED_S)
    outcome: _Outcome | None = None
    final_status: dict[str, _Final] = Field(default_factory=dict)
    sensed_obstacles: list[dict[str, Any]] = Field(default_factory=list)


def checked_meta(meta: Any, path: FsPath) -> dict[str, Any]:
    """``meta`` (parsed ``meta.json``) with what the report reads type-checked."""
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: a JSON object of the recording's facts")
    try:
        checked = _Meta.model_validate(meta)
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(x) for x in first["loc"]) or "(top level)"
        raise ValueError(f"{path}: {where}: {first['msg']}") from None
    return checked.model_dump(exclude_unset=True)


def checked_table(
    data: np.ndarray, path: FsPath, numeric: tuple[str, ...], whole: tuple[str, ...]
) -> np.ndarray:
    """``data`` (a table read from ``path``) with its ``numeric`` columns numbers, its
    ``whole`` ones whole numbers, and its times ``t`` finite, within
    :data:`MAX_RECORDED_S`, where it has them (a column missing is an error where it is
    needed); an empty table as it is."""
    if data.size == 0:
        return data
    names = data.dtype.names or ()
    for col in numeric + whole:
        kinds = "iu" if col in whole else "iuf"
        if col in names and data.dtype[col].kind not in kinds:
            kind = "whole numbers" if col in whole else "numbers"
            raise ValueError(f"{path}: a column {col} of {kind} in every row")
    if "t" in names:
        t = data["t"].astype(float)
        # (a state heard before the recorder started is a little before 0)
        if not (np.isfinite(t).all() and np.abs(t).max() <= MAX_RECORDED_S):
            raise ValueError(f"{path}: times t within ±{MAX_RECORDED_S:g} s")
    return data
