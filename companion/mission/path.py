"""A polyline path parametrised by arc length, and the paper's line and sine paths."""

from __future__ import annotations

from bisect import bisect_right

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class Path:
    """A polyline through waypoints (M, 2), evaluated by arc length ``s`` in metres."""

    def __init__(self, waypoints: FloatArray) -> None:
        w = np.asarray(waypoints, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 1 or not np.isfinite(w).all():
            raise ValueError("waypoints must be a finite (M, 2) array with M ≥ 1")
        self.waypoints = w
        seg = np.diff(w, axis=0)
        self._seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._seg_dir = seg / np.maximum(self._seg_len, 1e-12)[:, None]
        self.cumulative = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        # The same, as floats: one arc length (a daemon's, or a neighbour's claim) is looked
        # up without numpy's per-call cost, with the same arithmetic (tests/unit/test_tick_cost.py).
        self._cum = self.cumulative.tolist()
        self._wp = w.tolist()
        self._dir = self._seg_dir.tolist()
        self._last_seg = max(len(self._seg_len) - 1, 0)

    @property
    def has_segments(self) -> bool:
        """At least two waypoints (a one-point path has no direction)."""
        return bool(self._dir)

    @property
    def length(self) -> float:
        """Total arc length, metres."""
        return float(self.cumulative[-1])

    def segment(self, s: FloatArray) -> NDArray[np.int64]:
        """Index of the segment holding each arc length (the last for the end point)."""
        one = _one(s)
        if one is not None:
            return np.full(np.shape(s), self._segment_of(one), dtype=np.int64)
        idx = np.searchsorted(self.cumulative, s, side="right") - 1
        return np.clip(idx, 0, max(len(self._seg_len) - 1, 0)).astype(np.int64)

    def waypoint_index(self, s: FloatArray) -> NDArray[np.int64]:
        """Index of the last waypoint reached at arc length ``s``."""
        one = _one(s)
        if one is not None:
            i = min(max(bisect_right(self._cum, one + 1e-9) - 1, 0), len(self._wp) - 1)
            return np.full(np.shape(s), i, dtype=np.int64)
        idx = np.searchsorted(self.cumulative, np.asarray(s) + 1e-9, side="right") - 1
        return np.clip(idx, 0, len(self.waypoints) - 1).astype(np.int64)

    def point(self, s: FloatArray) -> FloatArray:
        """Points (…, 2) at arc lengths ``s`` (clamped to the path)."""
        one = _one(s)
        if one is not None and self.has_segments:
            return np.array(self.point_of(one)).reshape(*np.shape(s), 2)
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        if len(self._seg_len) == 0:
            return np.broadcast_to(self.waypoints[0], (*s.shape, 2)).copy()
        i = self.segment(s)
        along = s - self.cumulative[i]
        return np.asarray(self.waypoints[i] + self._seg_dir[i] * along[..., None])

    def point_of(self, s: float) -> tuple[float, float]:
        """:meth:`point` of one arc length, as floats (no array made: a neighbour's claim is
        checked at every state in transit). The path must have a segment."""
        x = min(max(s, 0.0), self._cum[-1])
        j = self._segment_of(x)
        along = x - self._cum[j]
        (w0, w1), (d0, d1) = self._wp[j], self._dir[j]
        return w0 + d0 * along, w1 + d1 * along

    def tangent(self, s: FloatArray) -> FloatArray:
        """Unit direction (…, 2) of travel at arc lengths ``s`` (zero on a one-point path)."""
        s = np.asarray(s, dtype=np.float64)
        if len(self._seg_len) == 0:
            return np.zeros((*s.shape, 2))
        one = _one(s)
        if one is not None:
            return np.array(self._dir[self._segment_of(one)]).reshape(*s.shape, 2)
        return np.asarray(self._seg_dir[self.segment(s)])

    def _segment_of(self, s: float) -> int:
        """:meth:`segment` of one arc length."""
        return min(max(bisect_right(self._cum, s) - 1, 0), self._last_seg)

    def distance_to(self, points: FloatArray) -> FloatArray:
        """Shortest distance from each point (…, 2) to the polyline (cross-track error)."""
        p = np.asarray(points, dtype=np.float64)
        if len(self._seg_len) == 0:
            d0 = p - self.waypoints[0]
            return np.asarray(np.hypot(d0[..., 0], d0[..., 1]))
        a = self.waypoints[:-1]
        rel = p[..., None, :] - a
        t = np.clip((rel * self._seg_dir).sum(axis=-1), 0.0, self._seg_len)
        foot = a + self._seg_dir * t[..., None]
        d = p[..., None, :] - foot
        return np.asarray(np.hypot(d[..., 0], d[..., 1]).min(axis=-1))


def _one(s: FloatArray | float) -> float | None:
    """The arc length when ``s`` holds exactly one float64 (else None: numpy's way)."""
    if isinstance(s, float):
        return s
    if isinstance(s, np.ndarray) and s.size == 1 and s.dtype == np.float64:
        return float(s.reshape(-1)[0])
    return None


def line_path(start: tuple[float, float], end: tuple[float, float], spacing: float) -> Path:
    """Straight line from ``start`` to ``end`` with a waypoint every ``spacing`` metres.

    The paper's line is ``Path = [0:10:1000; 0:10:1000]'``: start (0, 0), end (1000, 1000),
    points every 10 in x and y (spacing 10·√2 along the line).
    """
    a, b = np.asarray(start, float), np.asarray(end, float)
    length = float(np.hypot(*(b - a)))
    count = max(1, round(length / spacing))
    t = np.linspace(0.0, 1.0, count + 1)
    return Path(a + (b - a) * t[:, None])


def sine_path(
    start: tuple[float, float], length: float, amplitude: float, wavelength: float, step: float
) -> Path:
    """Sine wave along x from ``start``: y = amplitude·sin(2π·x/wavelength), a point every
    ``step`` metres in x (the paper's Figure 7 shows such a path; its parameters are not
    printed)."""
    x = np.arange(0.0, length + step / 2, step)
    y = amplitude * np.sin(2.0 * np.pi * x / wavelength)
    return Path(np.stack([x, y], axis=1) + np.asarray(start, float))
