"""The sensed-obstacle message: what one vehicle knows of the sensed obstacles, shared.

Published on ``swarm/<s>/sensed/<id>`` (:mod:`companion.bus.vocabulary`) by each daemon
with sensing, at the status rate and whenever it learns a new one. UTF-8 JSON, at most
``MAX_SENSED_BYTES``::

    {"v": 1, "vehicle": 3, "obstacles": [
        {"id": 0, "seen": 1760000000.5,
         "kind": "circle", "centre": [500, 500], "radius": 25, "margin": 10}, ...]}

``id`` 0–65535 (the obstacle's index in ``mission.obstacles``: a real sensor would assign
its own), ``seen`` the wall-clock time (UNIX s) it was first seen, the rest a circle or
polygon of ``mission.obstacles`` (finite, in range; a polygon at most
``MAX_SENSED_POINTS`` vertices). At most ``MAX_KNOWN`` obstacles, distinct ids. Anything
else is refused whole with a :class:`~companion.bus.codec.PayloadError` reason; never an
exception of another kind.
"""

from __future__ import annotations

import json
import math
from typing import Any

from pydantic import TypeAdapter, ValidationError

from companion.bus.codec import PayloadError
from companion.mission.obstacles import ObstacleSpec
from companion.mission.sensing import MAX_KNOWN, MAX_SENSED_POINTS, Sensed

SENSED_VERSION = 1
MAX_SENSED_BYTES = 65536
MAX_OBSTACLE_ID = 65535
MAX_SEEN_S = 1e11
_SPEC: TypeAdapter[Any] = TypeAdapter(ObstacleSpec)


def encode_sensed(vehicle: int, items: list[Sensed]) -> bytes:
    """The JSON of ``items`` (raises ValueError when they cannot be carried)."""
    if len(items) > MAX_KNOWN or len({i.id for i in items}) != len(items):
        raise ValueError(f"at most {MAX_KNOWN} sensed obstacles, distinct ids")
    out = []
    for item in items:
        if not 0 <= item.id <= MAX_OBSTACLE_ID or not math.isfinite(item.seen):
            raise ValueError(f"sensed obstacle {item.id}: id or time not carried")
        geometry = item.spec.model_dump(mode="json", exclude={"sensed"})
        out.append({"id": item.id, "seen": item.seen, **geometry})
    data = json.dumps(
        {"v": SENSED_VERSION, "vehicle": vehicle, "obstacles": out}, separators=(",", ":")
    ).encode()
    if len(data) > MAX_SENSED_BYTES:
        raise ValueError("sensed message too long")
    return data


def decode_sensed(payload: bytes, key_vehicle: int) -> list[Sensed]:
    """Unpack and validate (see the module docstring); raises :class:`PayloadError`."""
    if len(payload) > MAX_SENSED_BYTES:
        raise PayloadError("oversize")
    try:
        data = json.loads(payload)
    except (ValueError, RecursionError):  # UnicodeDecodeError and JSONDecodeError included
        raise PayloadError("sensed_json") from None
    if not isinstance(data, dict) or set(data) != {"v", "vehicle", "obstacles"}:
        raise PayloadError("sensed_format")
    if data["v"] != SENSED_VERSION:
        raise PayloadError("version")
    if data["vehicle"] != key_vehicle or isinstance(data["vehicle"], bool):
        raise PayloadError("id_mismatch")
    obstacles = data["obstacles"]
    if not isinstance(obstacles, list) or len(obstacles) > MAX_KNOWN:
        raise PayloadError("sensed_format")
    out = [_one(o) for o in obstacles]
    if len({s.id for s in out}) != len(out):
        raise PayloadError("sensed_format")
    return out


def _one(o: Any) -> Sensed:
    if not isinstance(o, dict):
        raise PayloadError("sensed_format")
    oid, seen = o.get("id"), o.get("seen")
    if isinstance(oid, bool) or not isinstance(oid, int) or not 0 <= oid <= MAX_OBSTACLE_ID:
        raise PayloadError("sensed_format")
    if isinstance(seen, bool) or not isinstance(seen, int | float):
        raise PayloadError("sensed_format")
    if isinstance(seen, int) and not 0 <= seen <= MAX_SEEN_S:
        raise PayloadError("out_of_range")  # compared exactly: never a float of 4,000 digits
    if not math.isfinite(seen) or not 0.0 <= seen <= MAX_SEEN_S:
        raise PayloadError("out_of_range")
    geometry = {k: v for k, v in o.items() if k not in ("id", "seen")}
    points = geometry.get("points")
    if isinstance(points, list) and len(points) > MAX_SENSED_POINTS:
        raise PayloadError("out_of_range")
    try:
        spec = _SPEC.validate_python({**geometry, "sensed": True})
    except (ValidationError, TypeError, ValueError):
        raise PayloadError("sensed_geometry") from None
    return Sensed(oid, spec, float(seen))
