"""Mission as written in a config file: the path, and the transit speed."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from companion.mission.path import Path, line_path, sine_path

Point = tuple[float, float]


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class LinePathSpec(_Spec):
    """Straight line with a waypoint every ``spacing`` metres (the paper's first path)."""

    kind: Literal["line"] = "line"
    start: Point = (0.0, 0.0)
    end: Point = (1000.0, 1000.0)
    spacing: float = Field(10.0 * 2**0.5, gt=0)

    def build(self) -> Path:
        return line_path(self.start, self.end, self.spacing)


class SinePathSpec(_Spec):
    """Sine wave along x (the paper's second path)."""

    kind: Literal["sine"] = "sine"
    start: Point = (0.0, 0.0)
    length: float = Field(1000.0, gt=0, description="extent along x, metres")
    amplitude: float = Field(100.0, ge=0)
    wavelength: float = Field(500.0, gt=0)
    step: float = Field(10.0, gt=0, description="waypoint every this many metres in x")

    def build(self) -> Path:
        return sine_path(self.start, self.length, self.amplitude, self.wavelength, self.step)


class WaypointPathSpec(_Spec):
    """Explicit waypoints in the swarm frame, metres."""

    kind: Literal["waypoints"] = "waypoints"
    points: list[Point] = Field(min_length=1)

    def build(self) -> Path:
        return Path(np.asarray(self.points, dtype=np.float64))


PathSpec = Annotated[LinePathSpec | SinePathSpec | WaypointPathSpec, Field(discriminator="kind")]


class MissionSpec(_Spec):
    """Form around the path's first point, then move the circle along it."""

    path: PathSpec = Field(default_factory=LinePathSpec)
    transit_speed: float = Field(2.0, gt=0, description="speed of the circle's centre, m/s")
    transit_accel: float = Field(0.5, gt=0, description="its acceleration limit, m/s²")
