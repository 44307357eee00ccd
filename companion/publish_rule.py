"""When a state goes out under ``publish_every``, and how far apart states may be (pure:
the companion's config, its publisher and the offline simulator share it)."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import PlainValidator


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


MAX_STATE_SPACING_S = 0.1  # s between our periodic states that auto keeps to (see below)
MAX_EVERY = 10  # the largest publish_every a config may ask for
Setting = int | Literal["auto"]  # publish_every as written: N, or "auto"


def auto_publish_every(rate_hz: float, stale_after: float = math.inf) -> int:
    """``publish_every: auto`` at ``rate_hz``: the largest N (1..:data:`MAX_EVERY`) with
    N periods <= :data:`MAX_STATE_SPACING_S` (2 at 20 Hz, 1 at 10 Hz and below, 5 at
    50 Hz), and fewer while receivers that drop a sender silent for ``stale_after`` would
    drop us (:func:`publish_gap_problem`; 1 is the floor). Offline, 25 vehicles at 200 ms
    delay and 20 % loss, every setting with states <= 0.1 s apart met every target in
    100/100 seeds and every one >= 0.2 s apart failed some
    (docs/benchmarks/formation_quality_publish_every.md). The boundary is within (2 periods
    at 20 Hz are 0.1 s): computed from the rate with a rounding margin, 20 Hz gives 2."""
    every = min(max(math.floor(MAX_STATE_SPACING_S * rate_hz + 1e-9), 1), MAX_EVERY)
    while every > 1 and publish_gap_problem(every, 1.0 / rate_hz, stale_after) is not None:
        every -= 1
    return every


def resolve_publish_every(setting: Setting, rate_hz: float, stale_after: float) -> int:
    """The N that ``publish_every`` (``setting``: N, or ``auto``) means at ``rate_hz``
    with receivers' ``stale_after``."""
    return auto_publish_every(rate_hz, stale_after) if setting == "auto" else setting


def spacing_warning(setting: Setting, rate_hz: float) -> str | None:
    """Why an explicit ``setting`` at ``rate_hz`` sends states further apart than auto
    would (said once at start), or None when it does not."""
    if setting == "auto" or setting <= auto_publish_every(rate_hz):
        return None
    return (
        f"publish_every {setting} at {rate_hz:g} Hz sends states {setting / rate_hz:g} s "
        f"apart, more than {MAX_STATE_SPACING_S:g} s: offline (25 vehicles, 200 ms delay, "
        "20 % loss) states 0.2 s apart (every 4th at 20 Hz) met the formation targets in "
        "only 0.84 of seeds, 0.1 s apart in all (docs/benchmarks/"
        "formation_quality_publish_every.md); publish_every: auto keeps them 0.1 s apart"
    )


def publish_setting(value: object) -> Setting:
    """``publish_every`` from a config file: an integer 1..:data:`MAX_EVERY` or ``auto``
    (raises ValueError naming what was expected)."""
    if value == "auto" or (
        isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= MAX_EVERY
    ):
        return value
    shown = repr(value)
    shown = shown if len(shown) <= 40 else shown[:39] + "…"
    raise ValueError(f"an integer 1..{MAX_EVERY} or auto (got {shown})")


# publish_every in a config model: an integer 1..10 or "auto" (one message when neither).
PublishEvery = Annotated[Setting, PlainValidator(publish_setting, json_schema_input_type=Setting)]
