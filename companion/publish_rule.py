"""When a state goes out under ``publish_every``, and how far apart states may be (pure:
the companion's config, its publisher and the offline simulator share it)."""

from __future__ import annotations

from typing import Any


def publish_due(every: int, held: Any, urgent: Any, changed: Any, repeat: Any = False) -> Any:
    """The ``publish_every`` rule (``every``): a state goes out when ``held`` states were
    held back since the last one sent reach ``every`` − 1, when it is ``urgent``, when it
    ``changed`` (nothing sent yet, or a new phase, waypoint or flag), or when it is the
    ``repeat`` of such a state (:func:`repeat_next`). Element-wise on NumPy arrays too (the
    offline simulator decides for every vehicle at once)."""
    return (every <= 1) | urgent | changed | repeat | (held + 1 >= every)


def repeat_next(on: Any, sent: Any, urgent: Any, changed: Any) -> Any:
    """Whether the next tick's state goes out as a repeat (``on``: ``publish_repeat``): this
    tick's was ``sent`` and ``urgent`` or ``changed``, so a receiver that lost it hears the
    change one tick later rather than at the next periodic state. A repeat is sent once: it
    is itself neither urgent nor changed unless something new happened. Element-wise on
    NumPy arrays too."""
    return on & sent & (urgent | changed)


LOST_IN_A_ROW = 2  # states a receiver may miss in a row and still hear us within stale_after


def publish_gap_problem(every: int, period: float, stale_after: float) -> str | None:
    """Why states ``every`` periods apart are too far apart for receivers that drop a sender
    silent for ``stale_after``, or None when they are not: after :data:`LOST_IN_A_ROW` lost
    in a row the next must still come in time. (Half of ``stale_after`` was the rule once:
    the offline 10 Hz suite with 20 % loss at ``publish_every`` 4, 0.4 s apart within half
    of 1 s, never formed; docs/benchmarks/formation_quality_publish_every.md.)"""
    gap = (LOST_IN_A_ROW + 1) * every * period
    if gap <= stale_after:
        return None
    return (
        f"{every * period:g} s between states: {LOST_IN_A_ROW} lost in a row would leave "
        f"neighbours {gap:g} s without one, more than stale_after ({stale_after:g} s), so "
        "they would drop us"
    )
