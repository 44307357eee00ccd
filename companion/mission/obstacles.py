"""Static obstacles of a known map: circles and polygons, each with a margin.

A map compiles into convex *pieces*: a circle is one (a disc), a polygon one segment per
edge (each segment is convex, so the distance to it is a convex function of position and
a velocity bound along its nearest-point direction keeps that distance from shrinking by
more than the bound allows; crossing into a polygon means crossing one of its edges).

Two uses (:mod:`companion.mission.avoidance` applies them each tick):

- :meth:`ObstacleMap.nearest` gives, for one position, the offset to each piece's nearest
  point and its margin: what the velocity guard keeps clear of, like a neighbour.
- :func:`ring_radius_plan` gives the ring radius along the path: obstacles too large for
  the ring to pass over (``pass_over``) shrink the ring so it fits past them, gates
  included; smaller ones stay inside the ring or are passed vehicle by vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from swarm_common.config import FramePoint

FloatArray = NDArray[np.float64]


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class CircleObstacle(_Spec):
    """A disc in the swarm frame (north/east m); no vehicle comes within ``margin`` of it."""

    kind: Literal["circle"] = "circle"
    centre: FramePoint
    radius: float = Field(gt=0, le=1e5, description="m")
    margin: float = Field(10.0, ge=0, le=1e4, description="m kept clear of the edge")
    sensed: bool = Field(False, description="not on the map: known only once sensed")


class PolygonObstacle(_Spec):
    """A simple polygon (≥ 3 vertices, north/east m), kept clear by ``margin``."""

    kind: Literal["polygon"] = "polygon"
    points: list[FramePoint] = Field(min_length=3, max_length=1000)
    margin: float = Field(10.0, ge=0, le=1e4, description="m kept clear of the edges")
    sensed: bool = Field(False, description="not on the map: known only once sensed")

    @model_validator(mode="after")
    def _area(self) -> PolygonObstacle:
        p = np.asarray(self.points, dtype=float)
        x, y = p[:, 0], p[:, 1]
        if abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))) <= 1e-9:
            raise ValueError("a polygon obstacle needs a non-zero area")
        return self


ObstacleSpec = Annotated[CircleObstacle | PolygonObstacle, Field(discriminator="kind")]


class AvoidanceSpec(_Spec):
    """How the swarm passes the map's obstacles."""

    pass_over: float = Field(
        0.3, ge=0, description="× R: obstacles no larger (radius + margin) are passed over"
    )
    clearance: float = Field(10.0, ge=0, description="m between a shrunk ring and a margin")
    min_radius: float = Field(0.4, gt=0, le=1, description="× R: the ring never shrinks below")
    radius_slope: float = Field(0.5, gt=0, description="m of radius change per m of path")
    follow_distance: float = Field(
        15.0, gt=0, description="m outside a margin where boundary following starts"
    )
    excuse_distance: float = Field(
        5.0,
        ge=0,
        description="m outside a margin within which a vehicle's ring errors never hold "
        "progress (within the follow distance: while it is off its slot or the margin lies "
        "in its way to it)",
    )
    passing_pace: float = Field(
        0.5,
        ge=0,
        le=1,
        description="× transit speed: the least the centre moves at, in transit, while an "
        "obstacle deflects a vehicle of the view and the ring is not formed (slower by "
        "10 % per empty slot's worth of gap error; 0: it stops until formed)",
    )
    excuse_offset: float = Field(
        0.3,
        ge=0,
        description="m off its slot: a vehicle near a margin counts as deflected (two such "
        "neighbours, opposite, stay inside the formed test's release gap on a 15 m ring of 10)",
    )


@dataclass(frozen=True)
class ObstacleMap:
    """Convex pieces: discs (centre, radius + margin) and segments (a, b, margin)."""

    disc_centre: FloatArray  # (C, 2)
    disc_radius: FloatArray  # (C,) obstacle radius
    disc_margin: FloatArray  # (C,)
    seg_a: FloatArray  # (S, 2)
    seg_b: FloatArray  # (S, 2)
    seg_margin: FloatArray  # (S,)
    seg_owner: NDArray[np.int64]  # (S,) which polygon each segment belongs to
    poly_inside: tuple[FloatArray, ...]  # the polygons' vertices, for inside tests

    @classmethod
    def build(cls, specs: list[CircleObstacle | PolygonObstacle]) -> ObstacleMap:
        circles = [o for o in specs if isinstance(o, CircleObstacle)]
        polys = [o for o in specs if isinstance(o, PolygonObstacle)]
        a: list[FloatArray] = []
        b: list[FloatArray] = []
        margin: list[float] = []
        owner: list[int] = []
        for i, poly in enumerate(polys):
            p = np.asarray(poly.points, dtype=float)
            for j in range(len(p)):
                a.append(p[j])
                b.append(p[(j + 1) % len(p)])
                margin.append(poly.margin)
                owner.append(i)
        return cls(
            np.array([c.centre for c in circles], dtype=float).reshape(-1, 2),
            np.array([c.radius for c in circles], dtype=float),
            np.array([c.margin for c in circles], dtype=float),
            np.array(a, dtype=float).reshape(-1, 2),
            np.array(b, dtype=float).reshape(-1, 2),
            np.array(margin, dtype=float),
            np.array(owner, dtype=np.int64),
            tuple(np.asarray(p.points, dtype=float) for p in polys),
        )

    @property
    def empty(self) -> bool:
        return len(self.disc_radius) == 0 and len(self.seg_margin) == 0

    def nearest(self, pos: FloatArray) -> tuple[FloatArray, FloatArray]:
        """For one position (2,): offsets to every piece's nearest point (M, 2) and the
        margin to keep from it (M,). A disc's nearest point is on its edge."""
        rel = self.disc_centre - pos
        d = np.hypot(rel[:, 0], rel[:, 1])
        unit = rel / np.maximum(d, 1e-9)[:, None]
        disc = unit * (d - self.disc_radius)[:, None]
        ab = self.seg_b - self.seg_a
        t = np.clip(
            np.einsum("ij,ij->i", pos - self.seg_a, ab) / np.maximum((ab * ab).sum(1), 1e-12),
            0.0,
            1.0,
        )
        seg = self.seg_a + t[:, None] * ab - pos
        return np.concatenate([disc, seg]), np.concatenate([self.disc_margin, self.seg_margin])

    def blocks(self, a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
        """Per piece, in :meth:`nearest`'s order (M,): whether the straight segment from
        ``a`` to ``b`` (2,) comes within the piece's margin."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        disc = _point_segment(self.disc_centre, a, b) < self.disc_radius + self.disc_margin
        d = np.minimum(
            np.minimum(_point_segment(self.seg_a, a, b), _point_segment(self.seg_b, a, b)),
            np.minimum(
                _to_segments(a, self.seg_a, self.seg_b), _to_segments(b, self.seg_a, self.seg_b)
            ),
        )
        seg = (d < self.seg_margin) | _crossing(a, b, self.seg_a, self.seg_b)
        return np.concatenate([disc, seg])

    def clearance(self, points: FloatArray) -> FloatArray:
        """Signed distance of points (P, 2) from the nearest margin edge: < 0 inside one."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.full(len(points), np.inf)
        if len(self.disc_radius):
            rel = points[:, None, :] - self.disc_centre[None]
            d = np.hypot(rel[..., 0], rel[..., 1]) - self.disc_radius - self.disc_margin
            out = np.minimum(out, d.min(axis=1))
        if len(self.seg_margin):
            ab = self.seg_b - self.seg_a
            ap = points[:, None, :] - self.seg_a[None]
            t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
            foot = ap - t[..., None] * ab
            d = np.hypot(foot[..., 0], foot[..., 1])
            for i, poly in enumerate(self.poly_inside):
                inside = _inside(points, poly)
                mine = self.seg_owner == i
                d[:, mine] = np.where(inside[:, None], -d[:, mine], d[:, mine])
            out = np.minimum(out, (d - self.seg_margin).min(axis=1))
        return out

    def extents(self) -> tuple[FloatArray, FloatArray]:
        """Per obstacle (circles, then polygons): centre (O, 2) and radius + margin (O,)."""
        centres = [self.disc_centre]
        sizes = [self.disc_radius + self.disc_margin]
        for i, poly in enumerate(self.poly_inside):
            c = poly.mean(axis=0)
            margin = self.seg_margin[self.seg_owner == i][0]
            centres.append(c[None])
            sizes.append(np.array([np.hypot(*(poly - c).T).max() + margin]))
        return np.concatenate(centres).reshape(-1, 2), np.concatenate(sizes)

    def large(self, size: float) -> ObstacleMap:
        """The map without the obstacles whose radius + margin is at most ``size``."""
        _, sizes = self.extents()
        nc = len(self.disc_radius)
        keep_c = sizes[:nc] > size
        keep_p = sizes[nc:] > size
        keep_s = keep_p[self.seg_owner] if len(self.seg_owner) else np.zeros(0, dtype=bool)
        renumber = np.cumsum(keep_p) - 1
        return ObstacleMap(
            self.disc_centre[keep_c], self.disc_radius[keep_c], self.disc_margin[keep_c],
            self.seg_a[keep_s], self.seg_b[keep_s], self.seg_margin[keep_s],
            renumber[self.seg_owner[keep_s]].astype(np.int64),
            tuple(p for p, k in zip(self.poly_inside, keep_p, strict=True) if k),
        )  # fmt: skip


def _point_segment(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance of points (P, 2) from the one segment a→b."""
    ab = b - a
    t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    foot = a + t[:, None] * ab - points
    return np.asarray(np.hypot(foot[:, 0], foot[:, 1]))


def _to_segments(point: FloatArray, sa: FloatArray, sb: FloatArray) -> FloatArray:
    """Distance of one point (2,) from each segment sa→sb (S, 2)."""
    ab = sb - sa
    t = np.clip(
        np.einsum("ij,ij->i", point - sa, ab) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0
    )
    foot = sa + t[:, None] * ab - point
    return np.asarray(np.hypot(foot[:, 0], foot[:, 1]))


def _crossing(a: FloatArray, b: FloatArray, sa: FloatArray, sb: FloatArray) -> NDArray[np.bool_]:
    """Whether segment a→b properly crosses each segment sa→sb (S, 2)."""

    def side(p: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray:
        return np.asarray(
            (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
        )

    d1, d2 = side(sa, sb, a), side(sa, sb, b)
    d3, d4 = side(a, b, sa), side(a, b, sb)
    return np.asarray((d1 * d2 < 0) & (d3 * d4 < 0))


def _inside(points: FloatArray, poly: FloatArray) -> NDArray[np.bool_]:
    """Even-odd rule for points (P, 2) in one polygon (V, 2)."""
    x, y = points[:, 0:1], points[:, 1:2]
    ax, ay = poly[:, 0], poly[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    crosses = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = ax + (y - ay) * (bx - ax) / (by - ay)
    return np.asarray((crosses & (x < xc)).sum(axis=1) % 2 == 1)


@dataclass(frozen=True)
class RadiusPlan:
    """Ring radius along the path: sampled every ``step`` metres of arc length."""

    s: FloatArray
    radius: FloatArray

    def at(self, s: FloatArray) -> FloatArray:
        return np.interp(s, self.s, self.radius)


def ring_radius_plan(
    centre_at: FloatArray, s: FloatArray, obstacles: ObstacleMap, radius: float,
    spec: AvoidanceSpec,
) -> RadiusPlan:  # fmt: skip
    """The radius at path points ``centre_at`` (G, 2) with arc lengths ``s`` (G,).

    Raw: the clearance of the centre from every large obstacle's margin, less
    ``spec.clearance``, capped at R and floored at ``min_radius``·R. Then the largest
    function below the raw one whose slope is at most ``radius_slope`` (two sweeps), so the
    ring shrinks before a gate and grows back after it, at a bounded radial speed.
    """
    large = obstacles.large(spec.pass_over * radius)
    raw = np.full(len(s), radius)
    if not large.empty:
        raw = np.minimum(raw, large.clearance(centre_at) - spec.clearance)
    r = np.maximum(raw, spec.min_radius * radius)
    ds = np.diff(s)
    for i in range(1, len(r)):
        r[i] = min(r[i], r[i - 1] + spec.radius_slope * ds[i - 1])
    for i in range(len(r) - 2, -1, -1):
        r[i] = min(r[i], r[i + 1] + spec.radius_slope * ds[i])
    return RadiusPlan(np.asarray(s, dtype=float), r)
