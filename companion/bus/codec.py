"""The state message every vehicle publishes each tick: compact, versioned, validated.

Wire format (little-endian, 56 bytes), on the state key of :mod:`companion.bus.vocabulary`:

| field | type | unit / meaning |
|---|---|---|
| version | u8 | 2 (1 had no centre speed) |
| kind | u8 | 1 = state |
| vehicle | u16 | the sender's id; must equal the id in the key |
| boot | u32 | wall-clock second the daemon started: ordered, an earlier boot is refused |
| seq | u32 | increases by one per message of that boot |
| stamp | f64 | sender's clock, seconds (informational: staleness is judged on receipt) |
| north, east, down | 3 × f32 | m, swarm frame |
| v_north, v_east, v_down | 3 × f32 | m/s |
| s | f32 | m along the path |
| speed | f32 | m/s, the speed of the circle's centre along the path |
| waypoint | u16 | index of the last waypoint reached |
| phase | u8 | mission phase (``companion.mission.progress.Phase``) |
| flags | u8 | bit 0 formed, bit 1 armed, bit 2 in offboard, bit 3 in the ring; others 0 |

Anything else is rejected with a reason the caller counts: never an exception it must
guard, never a crash.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

VERSION = 2
KIND_STATE = 1
_FORMAT = struct.Struct("<BBHIIdffffffffHBB")
SIZE = _FORMAT.size
MAX_PAYLOAD = 512  # anything longer is refused before it is looked at

MAX_POSITION_M = 100_000.0
MAX_SPEED_MPS = 100.0
MAX_ARC_M = 1e7

FORMED = 1
ARMED = 2
OFFBOARD = 4
IN_RING = 8  # the sender flies the formation (not holding, landing or landed)


class StateMsg(NamedTuple):
    """One vehicle's published state (a tuple: made at the states' full rate)."""

    vehicle: int
    boot: int
    seq: int
    stamp: float
    pos: tuple[float, float, float]  # north, east, down (m, swarm frame)
    vel: tuple[float, float, float]
    s: float
    speed: float  # centre speed along the path, m/s
    waypoint: int
    phase: int
    flags: int

    @property
    def formed(self) -> bool:
        return bool(self.flags & FORMED)

    @property
    def in_ring(self) -> bool:
        return bool(self.flags & IN_RING)


class PayloadError(ValueError):
    """A payload that is not a valid state message; ``reason`` names why (for counters)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def encode(msg: StateMsg) -> bytes:
    """Pack a state message (raises ValueError on a value outside the wire format)."""
    try:
        return _FORMAT.pack(
            VERSION, KIND_STATE, msg.vehicle, msg.boot, msg.seq, msg.stamp, *msg.pos, *msg.vel,
            msg.s, msg.speed, msg.waypoint, msg.phase, msg.flags,
        )  # fmt: skip
    except struct.error as err:  # not a ValueError: an integer out of its field's range
        raise ValueError(str(err)) from None


def decode(payload: bytes, key_vehicle: int, phases: int = 3) -> StateMsg:
    """Unpack and validate; raises :class:`PayloadError` with a reason for anything wrong.

    Checks: size, version and kind, every number finite, positions, speeds and arc length in
    sane ranges, a known phase, and the sender's id equal to ``key_vehicle`` (the id taken
    from the key it arrived on: a key without one is rejected before this is called).
    """
    if len(payload) > MAX_PAYLOAD:
        raise PayloadError("oversize")
    if len(payload) != SIZE:
        raise PayloadError("size")
    (version, kind, vehicle, boot, seq, stamp, n, e, d, vn, ve, vd, s, speed, waypoint, phase,
     flags) = _FORMAT.unpack(payload)  # fmt: skip
    if version != VERSION:
        raise PayloadError("version")
    if kind != KIND_STATE:
        raise PayloadError("kind")
    # NaN and ±inf propagate through a sum; float32 fields cannot overflow a float64 one.
    if not math.isfinite(stamp + n + e + d + vn + ve + vd + s + speed):
        raise PayloadError("non_finite")
    if (
        max(abs(n), abs(e), abs(d)) > MAX_POSITION_M
        or max(abs(vn), abs(ve), abs(vd)) > MAX_SPEED_MPS
    ):
        raise PayloadError("out_of_range")
    if not 0.0 <= s <= MAX_ARC_M or not 0.0 <= speed <= MAX_SPEED_MPS or phase >= phases:
        raise PayloadError("out_of_range")
    if vehicle != key_vehicle:
        raise PayloadError("id_mismatch")
    return StateMsg(
        vehicle, boot, seq, stamp, (n, e, d), (vn, ve, vd), s, speed, waypoint, phase, flags
    )
