"""WGS-84 geodetic ↔ local NED tangent plane: the one conversion every part uses.

Each autopilot's local NED origin is its own home; the swarm shares one frame about a
swarm origin. Both are tangent planes made by this module (pymap3d underneath).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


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
