"""The cheaper forms of tick work say what the forms they replace said."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from companion.law.separation import stale_margin
from companion.safety import stale_margins
from companion.tick_log import TickLog, TickRecord


def test_stale_margins_equal_the_kernel_per_age() -> None:
    ages = np.array([0.0, -1.0, 0.05, 0.4, 3.0, 60.0, np.nan])
    want = [stale_margin(float(a), 3.0, 5.0) for a in ages]
    assert stale_margins(ages, 3.0, 5.0).tolist() == pytest.approx(want)


def test_a_tick_record_is_written_as_asdict_would(tmp_path: Path) -> None:
    rec = TickRecord(
        t=1.5, state="form", phase=0, s=0.0, centre_speed=0.0, own=[1.0, 2.0, -3.0, 0, 0, 0],
        neighbours=[1, 2], cmd_law=[0.1, 0.2, 0.0], reasons=["caps"], early="departed",
    )  # fmt: skip
    log = TickLog(str(tmp_path / "t.jsonl"))
    log.write(rec)
    log.close()
    assert json.loads((tmp_path / "t.jsonl").read_text()) == asdict(rec)


def test_heard_from_in_one_pass_equals_field_by_field() -> None:
    from companion.bus.codec import FORMED, StateMsg
    from companion.flight import heard_from
    from companion.neighbours import Entry

    def entry(v: int) -> Entry:
        pos, vel = (float(v), -float(v), -8.0), (0.5, v / 10, 0.0)
        msg = StateMsg(v, 1, 1, 0.0, pos, vel, 3.0 * v, 0.2, 0, v % 3, FORMED * (v % 2))
        return Entry(msg, 10.0 - v / 100)

    entries = [entry(v) for v in range(1, 6)]
    h = heard_from(entries, 10.0)
    assert h.pos.shape == (1, 5, 2) and h.pos[0].tolist() == [list(e.msg.pos[:2]) for e in entries]
    assert h.vel[0].tolist() == [list(e.msg.vel[:2]) for e in entries]
    assert h.ids[0].tolist() == [1, 2, 3, 4, 5] and h.ids.dtype == np.int64
    assert h.age[0].tolist() == pytest.approx([10.0 - e.received for e in entries])
    assert h.phase[0].tolist() == [e.msg.phase for e in entries]
    assert h.s[0].tolist() == [e.msg.s for e in entries] and h.speed[0].tolist() == [0.2] * 5
    assert h.formed[0].tolist() == [e.msg.formed for e in entries] and h.valid.all()
    empty = heard_from([], 10.0)
    assert empty.pos.shape == (1, 0, 2) and empty.ids.shape == (1, 0)
