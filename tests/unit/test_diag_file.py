"""A diagnostic file that fails (a full disk: ``/dev/full``) stops being written; the flight
goes on: no exception reaches the tick, and the companion keeps commanding its vehicle."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from companion.autopilot.interface import LandedState
from companion.config import CompanionConfig
from companion.daemon import Companion
from companion.diag_file import DiagnosticFile
from companion.tick_log import TickLog, TickRecord
from swarm_common.geodesy import GeoPoint
from tests.unit.companion_fakes import FakeAutopilot, FakeBus, FakeClock

FULL = "/dev/full"  # every write that reaches it fails with ENOSPC

pytestmark = pytest.mark.skipif(not Path(FULL).exists(), reason="needs /dev/full")


def test_a_full_disk_stops_the_file_once_with_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    f = DiagnosticFile(FULL, "tlog")
    with caplog.at_level(logging.WARNING, logger="companion"):
        f.write(b"x" * 100)
        f.flush()  # the buffered bytes reach the device here
        f.write(b"more")
        f.flush()
    assert not f.open and f.failed is not None and "space" in f.failed.lower()
    assert [r.message for r in caplog.records if "tlog /dev/full" in r.message] != []
    assert len(caplog.records) == 1
    f.close()  # closing a failed file is quiet


def test_a_file_that_works_is_written_and_closed(tmp_path: Path) -> None:
    f = DiagnosticFile(str(tmp_path / "t.bin"), "tlog")
    f.write(b"abc")
    f.flush()
    f.close()
    assert (tmp_path / "t.bin").read_bytes() == b"abc" and f.failed is None and not f.open


def test_a_tick_log_on_a_full_disk_turns_itself_off() -> None:
    log = TickLog(FULL)
    assert log.enabled and log.due("form")
    log.write(TickRecord(t=1.0, state="form", phase=0, s=0.0, centre_speed=0.0, own=None))
    assert not log.enabled and not log.due("transit")


def test_a_full_disk_never_fails_a_tick() -> None:
    cfg = CompanionConfig()
    clock = FakeClock()
    ap = FakeAutopilot(clock, GeoPoint(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt))
    ap.telemetry.ready = True
    ap.telemetry.landed = LandedState.ON_GROUND
    ap.place(0.0, 0.0, 0.0)
    c = Companion(cfg, 0, ap, FakeBus(alive=frozenset({0})), clock, tick_log=TickLog(FULL))
    for _ in range(10):
        clock.t += c.dt
        c.tick()
    assert c.counters["tick_error"] == 0
    assert not c.tick_log.enabled
