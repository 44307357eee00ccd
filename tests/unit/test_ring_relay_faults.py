"""One faulty member's relayed slot (issue 15 §3): bounded by the receiver's own view.

A relayed slot is taken only from a sender at least half the radius out whose slot lies
within ``RELAY_TOLERANCE`` spacings of the bearing the receiver sees it at
(:func:`companion.law.ring.ring_rotation`), so a member relaying garbage or a stale
constant cannot keep the ring from forming at Rc = R.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from companion.law.ring import RELAY_TOLERANCE, ring_rotation
from swarm_common.config import load_model
from swarm_tools.bench.formation_quality import BASE
from swarm_tools.formation_sim import engine
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.runner import run_experiment

SPACING = 2 * math.pi / 10


def _rotation(slots: list[float], radii: tuple[float, float] = (100.0, 100.0)) -> float:
    """The ego at 0 rad hears two vehicles at 0.2 and 0.4 rad (ranks 1, 2) of 10 slots."""
    return ring_rotation(
        0.0, 100.0, np.array([0.2, 0.4]), np.array(radii), np.array(slots), np.array([1, 2]),
        np.ones(2, dtype=bool), 10, 100.0,
    )  # fmt: skip


def test_a_relayed_slot_far_from_its_senders_bearing_is_ignored() -> None:
    honest = _rotation([0.2, math.nan])  # neighbour 1 sits on its slot
    for wrong in (0.2 + 1.5 * RELAY_TOLERANCE * SPACING, -2.0, math.pi):
        assert _rotation([0.2, wrong]) == pytest.approx(honest)


def test_a_relayed_slot_near_its_senders_bearing_is_still_used() -> None:
    near = 0.4 + 0.5 * RELAY_TOLERANCE * SPACING
    assert _rotation([math.nan, near]) != pytest.approx(_rotation([math.nan, math.nan]))


def test_a_sender_near_the_centre_relays_nothing() -> None:
    # Its bearing says nothing, so nothing can confirm its slot.
    assert _rotation([0.2, 0.5], radii=(100.0, 40.0)) == pytest.approx(
        _rotation([0.2, math.nan], radii=(100.0, 40.0))
    )


def test_one_garbage_relay_moves_the_slot_by_less_than_a_spacing() -> None:
    honest = _rotation([0.2, 0.4])
    rng = np.random.default_rng(1)
    worst = max(
        abs(math.remainder(_rotation([0.2, g]) - honest, 2 * math.pi))
        for g in rng.uniform(-math.pi, math.pi, 500)
    )
    assert worst < SPACING / 2


# --------------------------------------------------------------- the ring forming
def _faulty(kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Vehicle 0 publishes a bad slot: a fresh random one every step, or always 1 rad."""
    published: Callable[..., Any] = engine._published
    rng = np.random.default_rng(7)

    def bad(*args: Any, **kwargs: Any) -> Any:
        state = published(*args, **kwargs)
        if state.slot is not None:
            state.slot[0] = rng.uniform(-math.pi, math.pi) if kind == "garbage" else 1.0
        return state

    monkeypatch.setattr(engine, "_published", bad)


@pytest.mark.parametrize("kind", ["garbage", "constant"])
def test_one_member_relaying_a_bad_slot_cannot_stop_the_ring_forming_at_rc_r(
    kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    _faulty(kind, monkeypatch)
    data = load_model(BASE, FormationSimConfig).model_dump()
    law = data["distributed"]
    data.update(
        distributed={**law, "comm_range": law["radius"]},
        missions={"line": data["missions"]["line"]},
        seed=3, seeds=1, form_only=True, max_time=300,
    )  # fmt: skip
    result = run_experiment(FormationSimConfig.model_validate(data), None, plot=False, log=False)
    (run,) = result["missions"]["line"]["runs"]
    assert run["formed"] and run["form_ratio"] <= 1.5, run["form_ratio"]
    assert run["min_separation_m"] >= law["safety_distance"]
