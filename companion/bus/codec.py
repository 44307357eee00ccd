"""The state message every vehicle publishes each tick: compact, versioned, validated.

Wire format, version 2 (little-endian, 56 bytes), on the state key of
:mod:`companion.bus.vocabulary`:

| field | type | unit / meaning |
|---|---|---|
| version | u8 | 2 (1 had no centre speed) |
| kind | u8 | 1 = state |
| vehicle | u16 | the sender's id; must equal the id in the key |
| boot | u32 | wall-clock second the daemon started (receivers order boots: ``boots.py``) |
| seq | u32 | increases by one per message of that boot |
| stamp | f64 | sender's clock, seconds (informational: staleness is judged on receipt) |
| north, east, down | 3 × f32 | m, swarm frame |
| v_north, v_east, v_down | 3 × f32 | m/s |
| s | f32 | m along the path |
| speed | f32 | m/s, the speed of the circle's centre along the path |
| waypoint | u16 | index of the last waypoint reached |
| phase | u8 | mission phase (``companion.mission.progress.Phase``) |
| flags | u8 | bit 0 formed, bit 1 armed, bit 2 in offboard, bit 3 in the ring, bit 4 surprise |

Flag bit 4 (*surprise*, since session 10) says the pose departs from what the sender's
previous state predicts (:meth:`companion.publisher.StatePublisher.message`): it is then
urgent to its receivers (:mod:`companion.urgency`; such a state is also sent on the sender's
urgent key, which wakes them). The other bits are 0: a state with one set is
rejected (``flags``, counted), so a later meaning of them is refused, never misread.
Receivers before session 10 did not check the flags: they ignore bit 4 (and judged a
departure from the prediction themselves).

Version 3 (leader mode, 80 bytes) is version 2's fields followed by the sender's leader view
(:mod:`companion.mission.leader`); a sender in path mode still sends version 2, and either
version is accepted:

| field | type | unit / meaning |
|---|---|---|
| centre north, east | 2 × f32 | m, the centre it flies around (for its next tick) |
| centre v_north, v_east | 2 × f32 | m/s |
| leader | u16 | whom it takes for the leader; 65535 = none |
| hop | u8 | hop index from that leader (0: it leads; 255: no fresh leader) |
| known | u8 | 1 when it has a centre at all, else 0 |
| leader age | f32 | s since its freshest news of that leader |

Version 4 (path mode with the ring relay, 60 bytes) is version 2's fields followed by the
sender's slot bearing, so vehicles hearing only arcs of the ring agree on one rotation
(:func:`companion.law.ring.ring_rotation`); a sender with no slot yet sends version 2:

| field | type | unit / meaning |
|---|---|---|
| slot | f32 | rad in [−π, π], bearing of the sender's own slot about its centre |

Anything else is rejected with a reason the caller counts: never an exception it must
guard, never a crash.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

VERSION = 2
VERSION_LEAD = 3
VERSION_SLOT = 4
KIND_STATE = 1
_FORMAT = struct.Struct("<BBHIIdffffffffHBB")
_LEAD = struct.Struct("<ffffHBBf")
_SLOT = struct.Struct("<f")
_IDENT = struct.Struct("<II")  # boot, seq: after version, kind and vehicle
SIZE = _FORMAT.size
SIZE_LEAD = SIZE + _LEAD.size
SIZE_SLOT = SIZE + _SLOT.size
_VERSION_OF_SIZE = {SIZE: VERSION, SIZE_LEAD: VERSION_LEAD, SIZE_SLOT: VERSION_SLOT}
MAX_SLOT_RAD = math.pi + 1e-6  # π rounded to float32 lies just above math.pi
NO_LEADER_WIRE = 0xFFFF
MAX_LEAD_AGE_S = 1e6
MAX_PAYLOAD = 512  # anything longer is refused before it is looked at

MAX_POSITION_M = 100_000.0
MAX_SPEED_MPS = 100.0
MAX_ARC_M = 1e7

FORMED = 1
ARMED = 2
OFFBOARD = 4
IN_RING = 8  # the sender flies the formation (not holding, landing or landed)
SURPRISE = 16  # the pose departs from the sender's previous state's prediction
KNOWN_FLAGS = FORMED | ARMED | OFFBOARD | IN_RING | SURPRISE


class LeadInfo(NamedTuple):
    """A sender's leader view (leader mode only)."""

    centre: tuple[float, float]
    centre_vel: tuple[float, float]
    leader: int  # −1: none
    hop: int
    known: bool
    age: float  # s since its freshest news of ``leader``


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
    lead: LeadInfo | None = None  # version 3 only
    slot: float | None = None  # version 4 only: the sender's slot bearing, rad

    @property
    def formed(self) -> bool:
        return bool(self.flags & FORMED)

    @property
    def in_ring(self) -> bool:
        return bool(self.flags & IN_RING)

    @property
    def surprise(self) -> bool:
        return bool(self.flags & SURPRISE)


class PayloadError(ValueError):
    """A payload that is not a valid state message; ``reason`` names why (for counters)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def encode(msg: StateMsg) -> bytes:
    """Pack a state message (raises ValueError on a value outside the wire format).

    A leader view is sent as version 3, else a slot as version 4 (leader mode has no ring
    relay: a slot beside a leader view is not sent), else version 2.
    """
    lead, slot = msg.lead, msg.slot
    if lead is None and slot is not None and not abs(slot) <= MAX_SLOT_RAD:
        raise ValueError(f"slot bearing {slot} outside [-pi, pi]")
    version = VERSION_LEAD if lead is not None else VERSION if slot is None else VERSION_SLOT
    try:
        head = _FORMAT.pack(
            version, KIND_STATE, msg.vehicle, msg.boot, msg.seq, msg.stamp, *msg.pos, *msg.vel,
            msg.s, msg.speed, msg.waypoint, msg.phase, msg.flags,
        )  # fmt: skip
        if lead is None:
            return head if slot is None else head + _SLOT.pack(slot)
        leader = NO_LEADER_WIRE if lead.leader < 0 else lead.leader
        return head + _LEAD.pack(
            *lead.centre, *lead.centre_vel, leader, lead.hop, int(lead.known), lead.age
        )
    except struct.error as err:  # not a ValueError: an integer out of its field's range
        raise ValueError(str(err)) from None


def sender_sequence(payload: bytes) -> tuple[int, int] | None:
    """A state payload's (boot, sequence), read without decoding it (None: not the size of
    any version's state)."""
    if len(payload) not in _VERSION_OF_SIZE:
        return None
    boot, seq = _IDENT.unpack_from(payload, 4)
    return boot, seq


def decode(payload: bytes, key_vehicle: int, phases: int = 3) -> StateMsg:
    """Unpack and validate; raises :class:`PayloadError` with a reason for anything wrong.

    Checks: size, version and kind, every number finite, positions, speeds and arc length in
    sane ranges, a known phase, and the sender's id equal to ``key_vehicle`` (the id taken
    from the key it arrived on: a key without one is rejected before this is called).
    """
    size = len(payload)
    if size > MAX_PAYLOAD:
        raise PayloadError("oversize")
    expected = _VERSION_OF_SIZE.get(size)
    if expected is None:
        raise PayloadError("size")
    (version, kind, vehicle, boot, seq, stamp, n, e, d, vn, ve, vd, s, speed, waypoint, phase,
     flags) = _FORMAT.unpack_from(payload)  # fmt: skip
    if version != expected:
        raise PayloadError("version")
    if kind != KIND_STATE:
        raise PayloadError("kind")
    # NaN and ±inf propagate through a sum; float32 fields cannot overflow a float64 one.
    if not math.isfinite(stamp + n + e + d + vn + ve + vd + s + speed):
        raise PayloadError("non_finite")
    # Finite from here: a bound compared both ways is the bound on the magnitude.
    p, v = MAX_POSITION_M, MAX_SPEED_MPS
    if not (
        -p <= n <= p and -p <= e <= p and -p <= d <= p
        and -v <= vn <= v and -v <= ve <= v and -v <= vd <= v
        and 0.0 <= s <= MAX_ARC_M and 0.0 <= speed <= v and phase < phases
    ):  # fmt: skip
        raise PayloadError("out_of_range")
    if flags & ~KNOWN_FLAGS:
        raise PayloadError("flags")
    if vehicle != key_vehicle:
        raise PayloadError("id_mismatch")
    if version == VERSION:
        return StateMsg(
            vehicle, boot, seq, stamp, (n, e, d), (vn, ve, vd), s, speed, waypoint, phase, flags
        )
    lead = _decode_lead(payload) if version == VERSION_LEAD else None
    slot = _decode_slot(payload) if version == VERSION_SLOT else None
    return StateMsg(
        vehicle, boot, seq, stamp, (n, e, d), (vn, ve, vd), s, speed, waypoint, phase, flags,
        lead, slot,
    )  # fmt: skip


def _decode_slot(payload: bytes) -> float:
    (slot,) = _SLOT.unpack_from(payload, SIZE)
    if not math.isfinite(slot):
        raise PayloadError("non_finite")
    if abs(slot) > MAX_SLOT_RAD:
        raise PayloadError("out_of_range")
    return float(slot)


def _decode_lead(payload: bytes) -> LeadInfo:
    cn, ce, cvn, cve, leader, hop, known, age = _LEAD.unpack_from(payload, SIZE)
    if not math.isfinite(cn + ce + cvn + cve + age):
        raise PayloadError("non_finite")
    if (
        max(abs(cn), abs(ce)) > MAX_POSITION_M
        or max(abs(cvn), abs(cve)) > MAX_SPEED_MPS
        or not 0.0 <= age <= MAX_LEAD_AGE_S
        or known > 1
    ):
        raise PayloadError("out_of_range")
    return LeadInfo(
        (cn, ce), (cvn, cve), -1 if leader == NO_LEADER_WIRE else leader, hop, bool(known), age
    )
