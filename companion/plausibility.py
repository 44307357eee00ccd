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
    def bounds(self) -> tuple[float, float, float, float]:
        """The operating area (north low, high, east low, high), computed once."""
        return self.area()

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
    """What can be believed of ``msg``, received at ``now``."""
    if held is not None and held.msg.boot != msg.boot:
        held = None  # another boot: nothing to compare with
    elapsed = _elapsed(msg, held, now) if held is not None else (0.0, 0.0)
    refused = _refused(msg, held, elapsed, limits)
    if refused is not None:
        return Verdict(refused=refused)
    return Verdict(distrusted=_progress_distrusted(msg, held, elapsed[1], limits))


def _elapsed(msg: StateMsg, held: Held, now: float) -> tuple[float, float]:
    """(seconds we saw pass, seconds the sender says passed, bounded by ours + jitter)."""
    since = max(now - held.received, 0.0)
    # A burst that the network delayed arrives together: the sender's stamps (differences
    # within one boot, on its own clock) say how far apart the states really are.
    return since, min(max(msg.stamp - held.msg.stamp, 0.0), since + 1.0) + 0.1


def _refused(
    msg: StateMsg,
    held: Held | None,
    elapsed: tuple[float, float],
    limits: Limits,
) -> str | None:
    fast = limits.fast
    if math.hypot(msg.vel[0], msg.vel[1]) > fast or abs(msg.vel[2]) > fast:
        return "too_fast"
    n_lo, n_hi, e_lo, e_hi = limits.bounds
    if not (n_lo <= msg.pos[0] <= n_hi and e_lo <= msg.pos[1] <= e_hi):
        return "outside_area"
    if held is None:  # nothing (of this boot) to compare with
        return None
    last = held.msg
    if not serial_newer(msg.seq, last.seq):
        return "replayed"
    since, sent_apart = elapsed
    if (msg.seq - last.seq) % (1 << 32) > (since + 1.0) * MAX_PUBLISH_HZ:
        return "sequence_jump"
    if math.hypot(msg.pos[0] - last.pos[0], msg.pos[1] - last.pos[1]) > (
        fast * sent_apart + limits.jump_margin
    ):
        return "position_jump"
    return None


def _progress_distrusted(
    msg: StateMsg, held: Held | None, elapsed: float, limits: Limits
) -> str | None:
    """``held``: the last accepted state of the same boot (None: none)."""
    centre_fast = limits.centre_fast
    if msg.speed > centre_fast:
        return "centre_too_fast"
    if msg.s > limits.path.length + limits.arc_margin:
        return "beyond_path"
    if msg.phase >= Phase.TRANSIT:
        centre = limits.path.point(np.array([msg.s]))[0]
        off = abs(math.hypot(msg.pos[0] - centre[0], msg.pos[1] - centre[1]) - limits.radius)
        if off > limits.ring_margin * limits.radius + limits.jump_margin:
            return "off_its_circle"
    if held is not None and msg.s > held.msg.s + centre_fast * elapsed + limits.arc_margin:
        return "progress_jump"
    return None
