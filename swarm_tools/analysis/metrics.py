"""Formation-quality metrics (definitions in ../shared/reference/formation.md §3).

Snapshot metrics take positions (N, 2) of the ring vehicles and a centre (2,); series
metrics take per-step values. Units are in the names returned by :func:`snapshot`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Snapshot:
    """Shape of the ring at one instant."""

    radius_rms_m: float
    radius_max_m: float
    radius_rms_rel: float  # ÷ R
    gap_cv: float  # std(angular gaps) ÷ (2π/N)
    gap_max_rel: float  # max |gap − 2π/N| ÷ (2π/N)
    chord_cv: float  # std(neighbour chords) ÷ ideal chord
    min_separation_m: float
    min_separation_ratio: float  # ÷ ideal chord 2R·sin(π/N)
    centroid_offset_m: float  # |centroid − centre|


def ideal_chord(radius: float, n: int) -> float:
    """Chord between neighbours of n vehicles evenly spaced on a circle of ``radius``."""
    return 2.0 * radius * math.sin(math.pi / max(n, 2))


def angular_gaps(pos: FloatArray, centre: FloatArray) -> FloatArray:
    """Gaps (N,) between consecutive bearings around ``centre``, summing to 2π."""
    rel = pos - centre
    phi = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
    return np.asarray(np.diff(np.concatenate([phi, [phi[0] + 2 * np.pi]])))


def min_separation(pos: FloatArray) -> float:
    """Smallest pairwise distance (inf for fewer than two vehicles)."""
    if len(pos) < 2:
        return math.inf
    d = pos[:, None, :] - pos[None, :, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(dist, np.inf)
    return float(dist.min())


def snapshot(pos: FloatArray, centre: FloatArray, radius: float) -> Snapshot:
    """All shape metrics of one instant."""
    n = len(pos)
    rel = pos - centre
    err = np.hypot(rel[:, 0], rel[:, 1]) - radius
    gaps = angular_gaps(pos, centre)
    g = 2 * np.pi / n
    rel_sorted = rel[np.argsort(np.arctan2(rel[:, 1], rel[:, 0]))]
    chords = np.hypot(*(np.roll(rel_sorted, -1, axis=0) - rel_sorted).T)
    chord = ideal_chord(radius, n)
    sep = min_separation(pos)
    rms = float(np.sqrt(np.mean(err**2)))
    return Snapshot(
        radius_rms_m=rms,
        radius_max_m=float(np.abs(err).max()),
        radius_rms_rel=rms / radius,
        gap_cv=float(gaps.std() / g),
        gap_max_rel=float(np.abs(gaps - g).max() / g),
        chord_cv=float(chords.std() / chord),
        min_separation_m=sep,
        min_separation_ratio=sep / chord,
        centroid_offset_m=float(np.hypot(*(pos.mean(axis=0) - centre))),
    )


def algebraic_connectivity(pos: FloatArray, comm_range: float, tolerance: float = 1e-6) -> float:
    """λ2 of the Laplacian of the disk graph ``D ≤ Rc·(1+tolerance)`` (0 if disconnected).

    The inequality is non-strict with a small tolerance: on the paper's ring Rc equals the
    diameter and antipodal pairs sit exactly at Rc (formation.md §0).
    """
    n = len(pos)
    if n < 2:
        return 0.0
    d = pos[:, None, :] - pos[None, :, :]
    adj = (np.hypot(d[..., 0], d[..., 1]) <= comm_range * (1 + tolerance)).astype(float)
    np.fill_diagonal(adj, 0.0)
    lap = np.diag(adj.sum(axis=1)) - adj
    return float(max(0.0, np.linalg.eigvalsh(lap)[1]))


def order_parameter(vel: FloatArray) -> float:
    """Vicsek order |Σv| ÷ Σ|v| (1 when translating together, ~0 when milling; 0 at rest)."""
    total = float(np.hypot(vel[:, 0], vel[:, 1]).sum())
    return float(np.hypot(*vel.sum(axis=0)) / total) if total > 1e-9 else 0.0


def first_held(ok: BoolArray, dwell_steps: int) -> int | None:
    """First index from which ``ok`` holds for ``dwell_steps`` consecutive steps, or None."""
    run = 0
    for i, good in enumerate(ok):
        run = run + 1 if good else 0
        if run >= dwell_steps:
            return i - dwell_steps + 1
    return None


def longest_run(flags: BoolArray) -> int:
    """Length of the longest run of consecutive true values."""
    best = run = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def percentile_summary(
    values: list[float], higher_is_better: bool = False
) -> dict[str, float | None]:
    """Median, p95 and worst of the finite values, and the fraction that is finite.

    For a metric where higher is better (a separation, a connectivity) "p95" is the value
    95 % of runs reach (the 5th percentile) and "worst" the smallest.
    """
    arr = np.asarray(values, dtype=float)
    finite = arr[np.isfinite(arr)]
    if finite.size == 0:
        return {"median": None, "p95": None, "worst": None, "finite_fraction": 0.0}
    return {
        "median": float(np.median(finite)),
        "p95": float(np.percentile(finite, 5 if higher_is_better else 95)),
        "worst": float(finite.min() if higher_is_better else finite.max()),
        "finite_fraction": float(finite.size / arr.size),
    }
