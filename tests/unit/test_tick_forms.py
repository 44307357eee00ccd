"""Session 12's cheaper tick forms give what the forms they replace gave, bit for bit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from companion.bus.codec import FORMED, IN_RING, LeadInfo, StateMsg
from companion.flight import _heard_lead, _heard_slot, heard_from
from companion.mission.vehicle_step import Heard
from companion.neighbours import Entry


def _heard_from_before(entries: list[Entry], now: float) -> Heard:
    """heard_from as it was until session 11 (tuples of rows, then fields picked)."""
    k = len(entries)
    msgs = [e.msg for e in entries]
    rows = np.array(
        [(*e.msg.pos[:2], *e.msg.vel[:2], e.received, e.msg.s, e.msg.speed) for e in entries],
        dtype=np.float64,
    ).reshape(1, k, 7)
    ints = np.array([(m.vehicle, m.phase) for m in msgs], dtype=np.int64).reshape(1, k, 2)
    return Heard(
        pos=rows[..., 0:2].copy(), vel=rows[..., 2:4].copy(), ids=ints[..., 0].copy(),
        valid=np.ones((1, k), dtype=bool), age=np.maximum(0.0, now - rows[..., 4]),
        phase=ints[..., 1].copy(), s=rows[..., 5].copy(), speed=rows[..., 6].copy(),
        formed=np.array([m.formed for m in msgs], dtype=bool).reshape(1, k),
        lead=_heard_lead(entries), slot=_heard_slot(msgs),
    )  # fmt: skip


def _same(a: object, b: object) -> None:
    """Equal field by field: the same dtypes, shapes and bits (NaN where NaN)."""
    if a is None or b is None:
        assert a is b
        return
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
        return
    assert type(a) is type(b) and dataclasses.is_dataclass(a)
    for f in dataclasses.fields(a):  # type: ignore[arg-type]
        _same(getattr(a, f.name), getattr(b, f.name))


def _random_entry(rng: np.random.Generator, v: int, extras: str) -> Entry:
    def f() -> float:
        return float(rng.choice([rng.normal(0, 300), 0.0, -0.0, rng.uniform(0, 1e-300)]))

    lead = slot = None
    if extras == "lead" and rng.random() < 0.7:
        lead = LeadInfo((f(), f()), (f(), f()), int(rng.integers(-1, 30)),
                        int(rng.integers(0, 256)), bool(rng.random() < 0.5), abs(f()))  # fmt: skip
    if extras == "slot" and rng.random() < 0.7:
        slot = float(rng.uniform(-math.pi, math.pi))
    flags = int(rng.integers(0, 32)) | (FORMED if rng.random() < 0.5 else 0) | IN_RING
    msg = StateMsg(v, 1, int(rng.integers(0, 2**32)), f(), (f(), f(), f()), (f(), f(), f()),
                   abs(f()), abs(f()), 0, int(rng.integers(0, 3)), flags, lead, slot)  # fmt: skip
    return Entry(msg, float(rng.uniform(0, 200)))


def test_heard_from_in_one_flat_list_equals_the_rows_it_replaced() -> None:
    rng = np.random.default_rng(12)
    for case in range(600):
        extras = ("none", "lead", "slot")[case % 3]
        k = int(rng.integers(0, 30))
        ids = rng.choice(np.arange(1, 65535), size=k, replace=False)
        entries = [_random_entry(rng, int(v), extras) for v in ids]
        now = float(rng.uniform(0, 250))
        _same(heard_from(entries, now), _heard_from_before(entries, now))
