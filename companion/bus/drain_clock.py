"""When the states of one drain of the bus arrived, as far as the receiver can tell.

States wait in Zenoh's ring between two drains and get their arrival time when drained
(no Python runs per sample as they arrive). Between drains a tick apart that is off by at
most the gap; after a long gap (the daemon stopped, a long collection, a swap storm) a
state drained now may have sat in the ring for all of it, a dead neighbour's last state
among them. Such a state is timed as if it arrived at the drain before the gap: its age
is never taken for less than it may be (the safe side is "not fresh").
"""

from __future__ import annotations

MIN_GAP_FRACTION = 0.25  # of ``stale_after``: a longer gap between drains is a stall
PERIODS = 2.0  # ticks: a gap of two periods is still the loop's normal pace


def max_drain_gap(stale_after: float, period: float) -> float:
    """The longest gap between two drains whose states are timed at the second (s): a
    quarter of ``stale_after``, or two tick periods if that is longer."""
    return max(MIN_GAP_FRACTION * stale_after, PERIODS * period)


def arrival_bound(now: float, last_drain: float, max_gap: float) -> float | None:
    """None if the states drained at ``now`` are timed ``now`` (the drain before was at
    most ``max_gap`` ago); otherwise the time they are taken to have arrived, the last
    drain's."""
    return last_drain if now - last_drain > max_gap else None
