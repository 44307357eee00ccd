"""Defence in depth on neighbour states: what physics and the mission allow, checked
even for authenticated peers (a compromised or broken companion is still a vehicle).

A state is refused, with a reason the caller counts, when it
- comes from a boot that is not the vehicle's live one (:mod:`companion.boots`, checked
  by the table first),
- does not advance the sequence, or jumps it further than the elapsed time allows
  (sequence numbers compare modulo 2³², so a wrap is an advance),
- flies faster than a vehicle can, or moves further than that speed allows since the last
  accepted state, or lies outside the operating area.

A state whose *progress* cannot be true (arc length beyond the centre's speed × elapsed
time plus a margin, a centre speed above the transit speed, beyond the path's end, or
transit claimed far from the circle around its claimed point of the path) keeps its
position, so that the separation guard still sees the vehicle, but its progress is never
adopted: refusing it whole would make a real vehicle invisible.

Pure: the table passes receipt times in (the receiver's monotonic clock); the sender's
stamps are used only as differences within one boot, never compared with our clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from companion.bus.codec import StateMsg
from companion.mission.path import Path
from companion.mission.progress import Phase

HALF = 1 << 31
MAX_PUBLISH_HZ = 200.0  # ticks plus early publishes: a bound, not the rate


def serial_newer(a: int, b: int) -> bool:
    """``a`` is after ``b`` in 32-bit serial number arithmetic (RFC 1982)."""
    return 0 < (a - b) % (1 << 32) < HALF


class Held(NamedTuple):
    """The last accepted state of a vehicle and when it was received."""

    msg: StateMsg
    received: float


@dataclass(frozen=True)
class Limits:
    """What the mission allows a neighbour to do."""

    v_max: float  # m/s, the law's horizontal speed limit
    vehicle_speed: float  # m/s a vehicle may really fly (its autopilot's RTL, say)
    transit_speed: float  # m/s, the centre's speed along the path
    radius: float  # m, the circle's radius
    path: Path
    area_margin: float  # m: the operating area is the path's box grown by this
    speed_factor: float = 1.5  # tolerated over-speed (tracking overshoot, estimation noise)
    jump_margin: float = 5.0  # m beyond what the speed allows (GPS noise, extrapolation)
    arc_margin: float = 5.0  # m of arc beyond what the centre speed allows
    ring_margin: float = 0.5  # fraction of R a vehicle in transit may be off its circle

    @cached_property
    def fast(self) -> float:
        """m/s: faster than this, a vehicle's state is refused."""
        return max(self.v_max * self.speed_factor + 1.0, self.vehicle_speed)

    @cached_property
    def centre_fast(self) -> float:
        """m/s: a centre speed above this is not believed."""
        return self.transit_speed * self.speed_factor + 0.5

    @cached_property
    def longest(self) -> float:
        """m: an arc length beyond this is not believed (the path's end and a margin)."""
        return self.path.length + self.arc_margin

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """The operating area (north low, high, east low, high), computed once."""
        return self.area()

    def centre_of(self, s: float) -> tuple[float, float]:
        """The path's point at arc length ``s`` (where a vehicle in transit claims its
        circle's centre is), as floats: :meth:`Path.point_of` where the path has a
        segment (the same bits as :meth:`Path.point`), else numpy's."""
        if self.path.has_segments and isinstance(s, float):
            return self.path.point_of(s)
        x, y = self.path.point(np.array([s]))[0].tolist()
        return x, y

    def area(self) -> tuple[float, float, float, float]:
        w = self.path.waypoints
        m = self.area_margin
        return (
            float(w[:, 0].min()) - m, float(w[:, 0].max()) + m,
            float(w[:, 1].min()) - m, float(w[:, 1].max()) + m,
        )  # fmt: skip


class Verdict(NamedTuple):
    """``refused``: drop the state; ``distrusted``: keep its position, not its progress."""

    refused: str | None = None
    distrusted: str | None = None


def check(msg: StateMsg, held: Held | None, now: float, limits: Limits) -> Verdict:
    """What can be believed of ``msg``, received at ``now``.

    One pass over the state (made for every neighbour state, 24 a tick: no helper calls on
    the way), in this order: speed, area, then against ``held`` (the last accepted state;
    one of another boot is nothing to compare with) the sequence and the distance moved;
    then the progress claims."""
    fast = limits.fast
    vel, pos = msg.vel, msg.pos
    if math.hypot(vel[0], vel[1]) > fast or abs(vel[2]) > fast:
        return _TOO_FAST
    n_lo, n_hi, e_lo, e_hi = limits.bounds
    north, east = pos[0], pos[1]
    if not (n_lo <= north <= n_hi and e_lo <= east <= e_hi):
        return _OUTSIDE_AREA
    last = None if held is None or held.msg.boot != msg.boot else held.msg
    sent_apart = 0.0
    if last is not None:
        assert held is not None
        step = (msg.seq - last.seq) % _SERIAL
        if not 0 < step < HALF:
            return _REPLAYED
        since = max(now - held.received, 0.0)
        if step > (since + 1.0) * MAX_PUBLISH_HZ:
            return _SEQUENCE_JUMP
        # A burst that the network delayed arrives together: the sender's stamps (differences
        # within one boot, on its own clock) say how far apart the states really are.
        sent_apart = min(max(msg.stamp - last.stamp, 0.0), since + 1.0) + 0.1
        last_pos = last.pos
        if math.hypot(north - last_pos[0], east - last_pos[1]) > (
            fast * sent_apart + limits.jump_margin
        ):
            return _POSITION_JUMP
    centre_fast = limits.centre_fast
    if msg.speed > centre_fast:
        return _CENTRE_TOO_FAST
    s = msg.s
    if s > limits.longest:
        return _BEYOND_PATH
    if msg.phase >= _TRANSIT:
        centre = limits.centre_of(s)  # floats: no array per state (24 a tick in transit)
        off = abs(math.hypot(north - centre[0], east - centre[1]) - limits.radius)
        if off > limits.ring_margin * limits.radius + limits.jump_margin:
            return _OFF_ITS_CIRCLE
    if last is not None and s > last.s + centre_fast * sent_apart + limits.arc_margin:
        return _PROGRESS_JUMP
    return _BELIEVED


_SERIAL = 1 << 32
_TRANSIT = int(Phase.TRANSIT)
_BELIEVED = Verdict()
_TOO_FAST = Verdict(refused="too_fast")
_OUTSIDE_AREA = Verdict(refused="outside_area")
_REPLAYED = Verdict(refused="replayed")
_SEQUENCE_JUMP = Verdict(refused="sequence_jump")
_POSITION_JUMP = Verdict(refused="position_jump")
_CENTRE_TOO_FAST = Verdict(distrusted="centre_too_fast")
_BEYOND_PATH = Verdict(distrusted="beyond_path")
_OFF_ITS_CIRCLE = Verdict(distrusted="off_its_circle")
_PROGRESS_JUMP = Verdict(distrusted="progress_jump")
