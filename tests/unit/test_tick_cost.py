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
