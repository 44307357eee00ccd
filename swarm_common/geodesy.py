"""WGS-84 geodetic ↔ local NED tangent plane: the one conversion every part uses.

Each autopilot's local NED origin is its own home; the swarm shares one frame about a
swarm origin. Both are tangent planes made by this module (pymap3d underneath).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")


@dataclass(frozen=True)
class GeoPoint:
    """Latitude and longitude in degrees, altitude in metres (above the WGS-84 ellipsoid,
    used as AMSL throughout: the simulator has no geoid)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


def geodetic_to_ned(
    lat_deg: float, lon_deg: float, alt_m: float, origin: GeoPoint
) -> tuple[float, float, float]:
    """North, east, down (m) of a geodetic point in the tangent plane at ``origin``."""
    n, e, d = pymap3d.geodetic2ned(
        lat_deg, lon_deg, alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return float(n), float(e), float(d)


class NedFrame:
    """The tangent plane at ``origin``, for converting one point at a time often (a daemon's
    own position, every tick): :func:`geodetic_to_ned`'s formulas (pymap3d's, WGS-84) in
    floats with the origin's terms computed once. It agrees with :func:`geodetic_to_ned` to
    within rounding (nanometres: libm's sines, not numpy's); the simulator and the tools
    keep :func:`geodetic_to_ned`."""

    def __init__(self, origin: GeoPoint) -> None:
        self.origin = origin
        lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
        self._xyz0 = _ecef(origin.lat_deg, origin.lon_deg, origin.alt_m)
        self._sin_lat0, self._cos_lat0 = math.sin(lat0), math.cos(lat0)
        self._sin_lon0, self._cos_lon0 = math.sin(lon0), math.cos(lon0)

    def ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """North, east, down (m) of a geodetic point."""
        x, y, z = _ecef(lat_deg, lon_deg, alt_m)
        x0, y0, z0 = self._xyz0
        u, v, w = x - x0, y - y0, z - z0
        sin_lat0, cos_lat0, sin_lon0, cos_lon0 = (
            self._sin_lat0, self._cos_lat0, self._sin_lon0, self._cos_lon0,
        )  # fmt: skip
        t = cos_lon0 * u + sin_lon0 * v
        east = -sin_lon0 * u + cos_lon0 * v
        up = cos_lat0 * t + sin_lat0 * w
        north = -sin_lat0 * t + cos_lat0 * w
        return north, east, -up


def _ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """pymap3d's ``geodetic2ecef`` (WGS-84, degrees) in floats."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    a, b = _WGS84.semimajor_axis, _WGS84.semiminor_axis
    cos_lat, sin_lat = math.cos(lat), math.sin(lat)
    n = a**2 / math.hypot(a * cos_lat, b * sin_lat)
    x = (n + alt_m) * cos_lat * math.cos(lon)
    y = (n + alt_m) * cos_lat * math.sin(lon)
    z = (n * (b / a) ** 2 + alt_m) * sin_lat
    return x, y, z


def ned_to_geodetic(north: float, east: float, down: float, origin: GeoPoint) -> GeoPoint:
    """The geodetic point at (north, east, down) metres from ``origin``."""
    lat, lon, alt = pymap3d.ned2geodetic(
        north, east, down, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return GeoPoint(float(lat), float(lon), float(alt))


def ned_to_geodetic_many(
    ned: np.ndarray, origins: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised :func:`ned_to_geodetic`: ``ned`` (N, 3) about ``origins`` (N, 3) of
    (lat, lon, alt); returns latitude, longitude (degrees) and altitude (m) arrays."""
    lat, lon, alt = pymap3d.ned2geodetic(
        ned[:, 0], ned[:, 1], ned[:, 2], origins[:, 0], origins[:, 1], origins[:, 2]
    )
    return np.asarray(lat), np.asarray(lon), np.asarray(alt)
