"""The safety filter: the last word on every velocity setpoint before it leaves.

In order: non-finite commands become zero; stale own telemetry or lost neighbours give
zero velocity, and after ``hold_after`` seconds of that, the autopilot's own hold; the
geofence (altitude band, plus a cylinder or polygon) turns the command back inside; the
separation guard (the law's own, :func:`companion.law.separation.separation_guard`)
overrides it near a neighbour; finally the speed and acceleration caps. Pure: the daemon
passes the time in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from companion.law.safety_kernel import guard_and_caps
from swarm_common.config import FramePoint


class Action(Enum):
    """What the daemon must do with the autopilot this tick."""

    FLY = "fly"  # send the filtered velocity
    STOP = "stop"  # send zero velocity (data not trustworthy, yet briefly)
    HOLD = "hold"  # command the autopilot's own hold mode and stop streaming


ALT_LIMIT = 10_000.0  # m from the origin: beyond, a geofence altitude is a typo


class Geofence(BaseModel):
    """Altitude band (m above the swarm origin) and a horizontal cylinder or polygon."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    # Above the origin, which may sit on a hill: below it is allowed, not a sign typo's 1e9.
    min_alt: float = Field(2.0, ge=-ALT_LIMIT, le=ALT_LIMIT, description="m")
    max_alt: float = Field(120.0, ge=-ALT_LIMIT, le=ALT_LIMIT, description="m")
    centre: FramePoint | None = Field(None, description="cylinder centre, north/east m")
    radius: float | None = Field(None, gt=0, description="cylinder radius, m")
    polygon: list[FramePoint] | None = Field(None, description="north/east m, ≥ 3 points")
    margin: float = Field(5.0, ge=0, description="start turning back this far from the edge, m")
    return_speed: float = Field(2.0, gt=0, description="m/s back inside")

    @model_validator(mode="after")
    def _shape(self) -> Geofence:
        if self.min_alt >= self.max_alt:
            raise ValueError("min_alt must be below max_alt")
        if (self.radius is None) != (self.centre is None):
            raise ValueError("a cylinder needs both centre and radius")
        if self.polygon is not None and len(self.polygon) < 3:
            raise ValueError("a polygon needs at least 3 points")
        if self.polygon is not None and _area(np.asarray(self.polygon, dtype=float)) <= 0.0:
            raise ValueError("a polygon needs a non-zero area")
        return self


class SafetyConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    max_speed_xy: float = Field(5.0, gt=0)
    max_climb: float = Field(2.0, gt=0)
    max_descent: float = Field(1.0, gt=0)
    max_accel: float = Field(3.0, gt=0, description="m/s², horizontal")
    safety_distance: float = Field(3.0, ge=0)
    response_lag: float = Field(
        0.3, ge=0, le=2, description="τ, s: the autopilot's velocity tracking time constant "
        "the separation guard allows for (PX4 ≈ 0.3 s; the same as law.response_lag)",
    )  # fmt: skip
    own_stale_after: float = Field(0.5, gt=0, description="s without own telemetry → stop")
    own_late_after: float = Field(
        1.5, gt=0, description="s own telemetry arrives later than the link's usual → stop"
    )
    hold_after: float = Field(2.0, gt=0, description="s of stop → autopilot hold")
    resume_after: float | None = Field(
        3.0, gt=0, description="s of trustworthy data before a safety hold resumes by itself "
        "(null: never, the operator's start resumes it)",
    )  # fmt: skip
    climb_margin: float = Field(
        0.5, ge=0, description="m kept beyond the safety distance while climbing (take-off "
        "drift and tracking error the commanded velocity does not show)",
    )  # fmt: skip
    vertical_clearance: float = Field(
        5.0, gt=0, description="m: others further above or below than this are not in the way"
    )
    geofence: Geofence = Field(default_factory=Geofence)


@dataclass(frozen=True)
class Obstacles:
    """Things to keep clear of that are not ring members: horizontal offsets from us (M, 2),
    and how much farther than the safety distance to stay from each (M,), m."""

    offsets: np.ndarray
    margins: np.ndarray


@dataclass(frozen=True)
class OwnState:
    pos: np.ndarray  # north, east, down (m, swarm frame; down negative above the origin)
    vel: np.ndarray
    age: float  # s since the telemetry was received
    lag: float = 0.0  # s it arrived later than usual (see companion.autopilot.report_lag)


@dataclass
class SafetyResult:
    velocity: np.ndarray  # north, east, down m/s
    action: Action
    reasons: list[str] = field(default_factory=list)


class SafetyFilter:
    """Stateful only in how long the data has been untrustworthy. ``blind``: why we may not
    hear every neighbour, set by the daemon (out of file descriptors): untrusted as well."""

    def __init__(self, cfg: SafetyConfig) -> None:
        self.cfg = cfg
        self.blind: str | None = None
        self._untrusted_since: float | None = None
        self._last: tuple[float, float, float] | None = None  # time, north, east of the output

    def base_velocity(self, measured: np.ndarray, now: float, dt: float) -> np.ndarray:
        """Where acceleration limits start: the horizontal velocity last sent, if it was
        sent in the last two ticks, else the measured one (see :class:`Egos`)."""
        if self._last is not None and now - self._last[0] <= 2.5 * dt:
            return np.array(self._last[1:])
        return np.asarray(measured[:2], dtype=float)

    def filter(
        self,
        command: np.ndarray,
        own: OwnState,
        neighbour_offsets: np.ndarray,
        neighbour_ages: np.ndarray,
        expect_neighbours: bool,
        now: float,
        dt: float,
        obstacles: Obstacles | None = None,
        extra_margin: float = 0.0,
    ) -> SafetyResult:
        """The velocity to send (and the action) for this tick. ``obstacles`` are kept
        clear of like neighbours, each at its own distance, but never expected;
        ``extra_margin`` m is kept beyond every distance (the climb's ``climb_margin``)."""
        cfg = self.cfg
        base = self.base_velocity(own.vel, now, dt)
        reasons: list[str] = []
        v = np.asarray(command, dtype=float).copy()
        if not np.isfinite(v).all():
            v[:] = 0.0
            reasons.append("non-finite command")
        untrusted = untrusted_because(
            cfg, own, len(neighbour_offsets), expect_neighbours, self.blind
        )
        if untrusted:
            since = self._untrusted_since if self._untrusted_since is not None else now
            self._untrusted_since = since
            if now - since >= cfg.hold_after:
                return self._out(
                    now, SafetyResult(np.zeros(3), Action.HOLD, [*untrusted, "holding"])
                )
            return self._out(now, SafetyResult(np.zeros(3), Action.STOP, untrusted))
        self._untrusted_since = None

        v = self._geofence(v, own, reasons)
        obstacles = obstacles if obstacles is not None else _NO_OBSTACLES
        offsets = _asc(neighbour_offsets, np.float64).reshape(-1, 3)
        ages = _asc(neighbour_ages, np.float64).reshape(-1)
        if len(ages) != len(offsets):
            raise ValueError("one age per neighbour offset")
        # The arrays cross as the kernel's dtypes and layouts (those it was warmed up with).
        gx, gy, changed, vx, vy = guard_and_caps(
            float(v[0]), float(v[1]), offsets, ages,
            _asc(obstacles.offsets, np.float64).reshape(-1, 2),
            _asc(obstacles.margins, np.float64).reshape(-1),
            cfg.safety_distance + max(extra_margin, 0.0), cfg.max_accel, cfg.max_speed_xy,
            float(dt), cfg.response_lag, float(min(max(own.age, 0.0), cfg.own_stale_after)),
            float(base[0]), float(base[1]),
        )  # fmt: skip
        if changed:
            v[0], v[1] = gx, gy
            reasons.append("separation")
        vz = min(max(float(v[2]), -cfg.max_climb), cfg.max_descent)
        if (vx, vy, vz) != (v[0], v[1], v[2]) and "caps" not in reasons:
            reasons.append("caps")
        return self._out(now, SafetyResult(np.array([vx, vy, vz]), Action.FLY, reasons))

    def reset(self) -> None:
        """Forget an earlier spell of untrustworthy data (a resume starts afresh)."""
        self._untrusted_since = None

    def _out(self, now: float, result: SafetyResult) -> SafetyResult:
        self._last = (now, float(result.velocity[0]), float(result.velocity[1]))
        return result

    def _geofence(self, v: np.ndarray, own: OwnState, reasons: list[str]) -> np.ndarray:
        fence = self.cfg.geofence
        alt = -float(own.pos[2])
        if alt < fence.min_alt and v[2] > 0.0:
            v[2] = -min(self.cfg.max_climb, fence.return_speed)
            reasons.append("geofence: below minimum altitude")
        elif alt > fence.max_alt and v[2] < fence.return_speed:
            v[2] = min(self.cfg.max_descent, fence.return_speed)
            reasons.append("geofence: above maximum altitude")
        inside, inward, depth = self._horizontal(np.asarray(own.pos[:2], dtype=float))
        if inward is not None and (not inside or depth < fence.margin):
            outward_speed = -float(v[0] * inward[0] + v[1] * inward[1])
            if not inside:
                v[0], v[1] = inward * fence.return_speed
                reasons.append("geofence: outside, returning")
            elif outward_speed > 0.0:
                # Near the edge: keep the along-edge part, scale what heads out to zero at it.
                keep = max(depth / max(fence.margin, 1e-9), 0.0)
                v[0] += inward[0] * outward_speed * (1.0 - keep)
                v[1] += inward[1] * outward_speed * (1.0 - keep)
                reasons.append("geofence: near edge")
        return v

    def _horizontal(self, p: np.ndarray) -> tuple[bool, np.ndarray | None, float]:
        """(inside, unit vector pointing inward, distance to the edge) for the fence."""
        fence = self.cfg.geofence
        if fence.radius is not None and fence.centre is not None:
            rel = p - np.asarray(fence.centre)
            r = float(np.hypot(*rel))
            inward = -rel / r if r > 1e-9 else np.array([1.0, 0.0])
            return r <= fence.radius, inward, abs(fence.radius - r)
        if fence.polygon is not None:
            poly = np.asarray(fence.polygon, dtype=float)
            inside = _point_in_polygon(p, poly)
            foot, dist = _nearest_on_boundary(p, poly)
            toward = (p - foot) if inside else (foot - p)  # from the edge inward
            n = float(np.hypot(*toward))
            if n < 1e-9:  # exactly on the edge: head for the polygon's centroid
                toward, n = poly.mean(axis=0) - p, float(np.hypot(*(poly.mean(axis=0) - p)))
            return inside, toward / max(n, 1e-9), dist
        return True, None, math.inf


_asc = np.ascontiguousarray
_NO_OBSTACLES = Obstacles(np.zeros((0, 2)), np.zeros(0))


def untrusted_because(
    cfg: SafetyConfig, own: OwnState, fresh_neighbours: int, expect_neighbours: bool,
    blind: str | None = None,
) -> list[str]:  # fmt: skip
    """Why this tick's data cannot be trusted to fly on (empty: it can)."""
    untrusted = [] if blind is None else [blind]
    if own.age > cfg.own_stale_after or not np.isfinite(own.pos).all():
        untrusted.append("own telemetry stale")
    elif own.lag > cfg.own_late_after:
        untrusted.append("own telemetry late")
    if expect_neighbours and fresh_neighbours == 0:
        untrusted.append("no fresh neighbour")
    return untrusted


def _area(poly: np.ndarray) -> float:
    """Unsigned shoelace area."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _point_in_polygon(p: np.ndarray, poly: np.ndarray) -> bool:
    inside = False
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        if (a[1] > p[1]) != (b[1] > p[1]):
            x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if p[0] < x:
                inside = not inside
    return inside


def _nearest_on_boundary(p: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, float]:
    best, best_d = poly[0], math.inf
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ab = b - a
        t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
        foot = a + t * ab
        d = float(np.hypot(*(p - foot)))
        if d < best_d:
            best, best_d = foot, d
    return best, best_d
