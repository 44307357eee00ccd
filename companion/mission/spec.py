"""Mission as written in a config file: the path, the transit speed, the guidance."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from companion.mission.leader import NO_LEADER, LeaderRule
from companion.mission.obstacles import AvoidanceSpec, ObstacleSpec
from companion.mission.path import Path, line_path, sine_path
from companion.mission.sensing import MAX_KNOWN, MAX_SENSED_POINTS, Obstacle, SensingSpec
from swarm_common.config import FramePoint

Point = FramePoint  # metres, each within ±1000 km
MAX_WAYPOINTS = 100_000


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class LinePathSpec(_Spec):
    """Straight line with a waypoint every ``spacing`` metres (the paper's first path)."""

    kind: Literal["line"] = "line"
    start: Point = (0.0, 0.0)
    end: Point = (1000.0, 1000.0)
    spacing: float = Field(10.0 * 2**0.5, gt=0)

    @model_validator(mode="after")
    def _bounded(self) -> LinePathSpec:
        length = float(np.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1]))
        if length / self.spacing > MAX_WAYPOINTS:
            raise ValueError(f"spacing too small: at most {MAX_WAYPOINTS} waypoints")
        return self

    def build(self) -> Path:
        return line_path(self.start, self.end, self.spacing)


class SinePathSpec(_Spec):
    """Sine wave along x (the paper's second path)."""

    kind: Literal["sine"] = "sine"
    start: Point = (0.0, 0.0)
    length: float = Field(1000.0, gt=0, le=2e6, description="extent along x, metres")
    amplitude: float = Field(100.0, ge=0, le=1e6)
    wavelength: float = Field(500.0, gt=0)
    step: float = Field(10.0, gt=0, description="waypoint every this many metres in x")

    @model_validator(mode="after")
    def _bounded(self) -> SinePathSpec:
        if self.length / self.step > MAX_WAYPOINTS:
            raise ValueError(f"step too small: at most {MAX_WAYPOINTS} waypoints")
        return self

    def build(self) -> Path:
        return sine_path(self.start, self.length, self.amplitude, self.wavelength, self.step)


class WaypointPathSpec(_Spec):
    """Explicit waypoints in the swarm frame, metres."""

    kind: Literal["waypoints"] = "waypoints"
    points: list[Point] = Field(min_length=1, max_length=MAX_WAYPOINTS)

    def build(self) -> Path:
        return Path(np.asarray(self.points, dtype=np.float64))


PathSpec = Annotated[LinePathSpec | SinePathSpec | WaypointPathSpec, Field(discriminator="kind")]


class LeaderSpec(_Spec):
    """Leader mode (``guidance: leader``): who leads first, who may take over, and when."""

    id: int | None = Field(0, ge=0, le=65534, description="first leader; null: elect one")
    candidates: list[int] | None = Field(
        None, description="ids that carry the path and may be elected (null: every vehicle)"
    )
    lost_after: float = Field(2.0, gt=0, le=60, description="s without news of the leader")
    min_pace: float = Field(
        0.5, ge=0, le=1, description="the leader's least speed ÷ transit speed while re-forming"
    )

    def rule(self) -> LeaderRule:
        cands = None if self.candidates is None else frozenset(self.candidates)
        first = NO_LEADER if self.id is None else self.id
        return LeaderRule(first, cands, self.lost_after, self.min_pace)


class MissionSpec(_Spec):
    """Form around the path's first point, then move the circle along it."""

    path: PathSpec = Field(default_factory=LinePathSpec)
    transit_speed: float = Field(2.0, gt=0, description="speed of the circle's centre, m/s")
    transit_accel: float = Field(0.5, gt=0, description="its acceleration limit, m/s²")
    obstacles: list[ObstacleSpec] = Field(
        default_factory=list, max_length=1000, description="the known map, swarm frame"
    )
    avoidance: AvoidanceSpec = Field(default_factory=AvoidanceSpec)
    sensing: SensingSpec | None = Field(
        None, description="obstacles marked sensed are known only within this range"
    )
    guidance: Literal["path", "leader"] = Field(
        "path", description="path: every vehicle flies the path; leader: only the leader does"
    )
    leader: LeaderSpec = Field(default_factory=LeaderSpec)

    @model_validator(mode="after")
    def _sensed(self) -> MissionSpec:
        sensed = [o for o in self.obstacles if o.sensed]
        if sensed and self.sensing is None:
            raise ValueError("obstacles marked sensed need mission.sensing")
        if len(sensed) > MAX_KNOWN:
            raise ValueError(f"at most {MAX_KNOWN} sensed obstacles")
        for o in sensed:
            if o.kind == "polygon" and len(o.points) > MAX_SENSED_POINTS:
                raise ValueError(f"a sensed polygon has at most {MAX_SENSED_POINTS} points")
        return self

    def map_obstacles(self) -> list[Obstacle]:
        """The known map: every obstacle not marked sensed."""
        return [o for o in self.obstacles if not o.sensed]

    def leader_rule(self) -> LeaderRule | None:
        """The leader rule in leader mode, None in path mode."""
        return self.leader.rule() if self.guidance == "leader" else None
