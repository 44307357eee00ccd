"""When a neighbour's new state is worth an early tick, and when one may run.

A state is **urgent** when it departs from what the neighbour's previous state predicts
(the sender publishes such a pose at once and flags it, :mod:`companion.publisher`), or when
the neighbour enters the separation influence distance around us. Early ticks are bounded:
at most one per control period, never closer than ``min_spacing`` to the tick before, and
none when the periodic tick is about as near. A sender publishes a state that may be urgent
to a neighbour (flagged a surprise, or :func:`entering` a neighbour's influence distance) on
its urgent key too, and only those wake the neighbours between ticks. Pure: no I/O, no
clock.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from companion.bus.codec import SURPRISE, StateMsg
from companion.neighbours import Entry
from companion.publisher import SURPRISE_M, SURPRISE_MPS

MAX_PREDICTION_S = 2.0  # a previous state older than this (sender's clock) predicts nothing
# × the period: an early tick never follows a tick sooner than this, nor runs this near the
# periodic tick (then the periodic tick takes the state). It is also what an urgent state
# waits at most at the window's edges: 2.5 ms at 20 Hz (0.2 until session 9: 10 ms).
MIN_SPACING = 0.05
LOOK_GAP = 0.1  # × the period: after a look that found nothing urgent, the next one waits this


def departed(msg: StateMsg, prev: StateMsg | None) -> bool:
    """``msg`` is not where ``prev`` (the same sender's earlier state) predicted."""
    if prev is None or prev.boot != msg.boot:
        return False
    dt = msg.stamp - prev.stamp
    if not 0.0 <= dt <= MAX_PREDICTION_S:
        return False
    dn = msg.pos[0] - prev.pos[0] - prev.vel[0] * dt
    de = msg.pos[1] - prev.pos[1] - prev.vel[1] * dt
    dv = math.hypot(msg.vel[0] - prev.vel[0], msg.vel[1] - prev.vel[1])
    return math.hypot(dn, de) > SURPRISE_M or dv > SURPRISE_MPS


Point = tuple[float, float, float]  # north, east, down (m, swarm frame)


def _near(pos: Point, own: Point, d: float, dz: float) -> bool:
    return abs(pos[2] - own[2]) < dz and math.hypot(pos[0] - own[0], pos[1] - own[1]) < d


def urgency(
    msg: StateMsg,
    prev: Entry | None,
    own: Point | None,
    influence: float,
    vertical_clearance: float,
) -> str | None:
    """Why ``msg`` calls for an early tick (``departed``, ``near``), or None.

    ``departed``: the sender flagged it, or it departs from ``prev``'s prediction (a sender
    before the flag; such a state never wakes the daemon, it is judged at a look another
    state woke). ``prev`` is the table's entry for the sender, ``own`` our last position
    (swarm frame), ``influence`` the separation influence distance: ``near`` is entering it
    (a neighbour already inside it is followed by the periodic ticks)."""
    before = prev.msg if prev is not None else None
    if msg.flags & SURPRISE or departed(msg, before):
        return "departed"
    inside = own is not None and _near(msg.pos, own, influence, vertical_clearance)
    was_inside = (
        own is not None
        and before is not None
        and _near(before.pos, own, influence, vertical_clearance)
    )
    return "near" if inside and not was_inside else None


def entering(
    own: Point,
    around: Iterable[tuple[int, Point]],
    near_before: frozenset[int],
    influence: float,
    vertical_clearance: float,
) -> tuple[frozenset[int], bool]:
    """The sender's side of ``near``: which of the vehicles ``around`` (id, last position)
    our position ``own`` is within the influence distance of, and whether one of them was
    not in ``near_before`` (the same at our previous publish): then this state enters its
    influence distance and is sent as urgent (it wakes them). The distance is symmetric,
    so this is what the neighbour's own :func:`urgency` finds, on its position as we last
    heard it."""
    # _near for each, inlined (one Python call per neighbour less, at the publish rate)
    north, east, down = own
    hypot = math.hypot
    near = frozenset(
        v for v, pos in around
        if abs(pos[2] - down) < vertical_clearance and hypot(pos[0] - north, pos[1] - east)
        < influence
    )  # fmt: skip
    return near, not near <= near_before


def watch_window(last_tick: float, next_tick: float, period: float) -> tuple[float, float]:
    """When between two ticks an arriving state can still call for an early tick: from
    ``MIN_SPACING`` after the last tick (one judged sooner would wait for that anyway) to
    ``MIN_SPACING`` before the next (then the periodic tick comes as soon). Outside it the
    bus need not be looked at: its states wait for the window, or for the periodic tick."""
    return last_tick + MIN_SPACING * period, next_tick - MIN_SPACING * period


def next_look(looked_at: float, period: float) -> float:
    """When the bus may be looked at again after a look at ``looked_at`` that found nothing
    urgent: states arriving meanwhile wait for it and are judged together, so a period has
    at most ``(1 - 2 * MIN_SPACING) / LOOK_GAP + 1`` looks (10) however its states are
    spread."""
    return looked_at + LOOK_GAP * period


def early_tick_at(
    urgent_at: float, last_tick: float, last_was_early: bool, next_tick: float, period: float
) -> float | None:
    """When to run the early tick an urgent state arriving at ``urgent_at`` calls for, or
    None: not after another early tick in this period, not within ``MIN_SPACING`` of the
    previous tick (it is delayed to that), and not if the periodic tick comes as soon."""
    if last_was_early:
        return None
    at = max(urgent_at, last_tick + MIN_SPACING * period)
    if at >= next_tick - MIN_SPACING * period:
        return None
    return at
