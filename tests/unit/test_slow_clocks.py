"""Clocks that run slow: late autopilot reports are stale, a starved simulator says so,
and a recorded flight tells how fast its autopilots' clocks ran."""

from __future__ import annotations

import itertools
import math
import os
import random
import struct
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.autopilot.interface import Telemetry
from companion.autopilot.report_lag import FLOOR_RISE, ReportLag
from companion.observe import own_state
from companion.safety import SafetyConfig, untrusted_because
from sim_bridge.config import FleetConfig
from sim_bridge.fleet import Fleet
from swarm_common.geodesy import GeoPoint
from swarm_tools.analysis.pace import autopilot_pace, slowest_pace
from swarm_tools.fleet.flight import sim_behind


def _feed(lag: ReportLag, arrivals: list[float], stamps: list[float]) -> list[float]:
    return [lag.update(a, s) for a, s in zip(arrivals, stamps, strict=True)]


def test_a_steady_link_with_jitter_shows_no_lag_beyond_its_jitter() -> None:
    rng = random.Random(3)
    stamps = [100.0 + 0.05 * k for k in range(2000)]  # 20 Hz for 100 s
    arrivals = [s - 90.0 + 0.004 + rng.uniform(0.0, 0.03) for s in stamps]
    lags = _feed(ReportLag(), arrivals, stamps)
    assert max(lags[100:]) <= 0.03 + 1e-9


def test_a_slow_autopilot_clock_makes_every_report_later_than_the_last() -> None:
    # A starved simulator: its clock advances 0.43 s per second of ours.
    stamps = [0.05 * 0.43 * k for k in range(400)]
    arrivals = [0.05 * k for k in range(400)]
    lags = _feed(ReportLag(), arrivals, stamps)
    assert lags[0] == 0.0
    assert abs(lags[-1] - (0.57 - FLOOR_RISE) * arrivals[-1]) < 0.05  # ~11 s behind after 20 s
    assert all(b >= a for a, b in itertools.pairwise(lags))


def test_a_queue_that_builds_and_drains_is_seen_and_then_forgotten() -> None:
    lag = ReportLag()
    for k in range(100):
        lag.update(0.05 * k, 0.05 * k)
    assert lag.update(5.0 + 1.2, 5.0) > 1.0  # held back 1.2 s in a queue
    assert lag.update(6.3, 6.3) < 1e-9  # on time again


def test_a_simulator_that_once_gives_up_a_second_is_never_late_enough_to_stop() -> None:
    # Found in the realism benchmark: one 1 s stall the simulator could not catch up, after
    # which its stamps stay 1 s behind ours. A floor that rose 0.02 s/s held every companion
    # "late" for a minute; the swarm went to hold.
    lag = ReportLag()
    arrivals = [0.05 * k for k in range(520)] + [27.0 + 0.05 * k for k in range(400)]
    stamps = [0.05 * k for k in range(520)] + [26.0 + 0.05 * k for k in range(400)]
    lags = _feed(lag, arrivals, stamps)
    assert max(lags) < SafetyConfig().own_late_after
    assert lags[520 + 200] < 1e-9  # 10 s later: on time again


def test_crystal_drift_over_an_hour_stays_negligible() -> None:
    lag = ReportLag()
    stamps = [1.0 * k for k in range(3600)]
    lags = _feed(lag, [s * (1 + 1e-4) for s in stamps], stamps)  # our clock 100 ppm fast
    assert max(lags) < 0.01


def test_a_reboot_starts_a_new_clock_and_unfilled_stamps_give_no_lag() -> None:
    lag = ReportLag()
    _feed(lag, [0.0, 1.0, 2.0], [500.0, 501.0, 502.0])
    assert lag.update(3.0, 0.5) == 0.0  # rebooted: time_boot_ms starts again
    assert lag.update(4.0, 1.5) < 1e-9
    unstamped = ReportLag()
    assert max(_feed(unstamped, [0.1 * k for k in range(50)], [0.0] * 50)) == 0.0
    assert unstamped.update(float("nan"), 1.0) == 0.0


def test_own_telemetry_that_arrives_late_stops_the_vehicle() -> None:
    origin = GeoPoint(47.0, 8.0, 490.0)
    t = Telemetry(lat=47.0, lon=8.0, alt=500.0, vel=(0.0, 0.0, 0.0), received=20.0)
    lag = ReportLag()
    lag.update(10.0, 3.0)
    t.lag = lag.update(20.0, 10.0)  # 3 s later than at first, the floor risen 1 s since
    own = own_state(t, origin, now=20.0)
    assert own is not None and own.age == 0.0 and abs(own.lag - 2.0) < 1e-9
    assert untrusted_because(SafetyConfig(), own, 3, True) == ["own telemetry late"]
    on_time = own_state(
        Telemetry(lat=47.0, lon=8.0, alt=500.0, received=20.0), GeoPoint(47.0, 8.0, 490.0), 20.0
    )
    assert on_time is not None and untrusted_because(SafetyConfig(), on_time, 3, True) == []


def test_the_simulator_says_when_it_runs_behind_real_time() -> None:
    lines: list[str] = []
    fleet = Fleet(FleetConfig(vehicles=1), lines.append)
    fleet._fell_behind(0.6)
    assert lines == []
    fleet._fell_behind(0.6)  # 1.2 s lost: said once
    fleet._fell_behind(5.0)
    assert len(lines) == 1 and "1.2 s behind real time" in lines[0]
    fleet._fell_behind(6.0)  # 10 s more
    assert len(lines) == 2 and fleet.behind_s == 12.2


def _tlog(path: Path, pairs: list[tuple[float, float]]) -> Path:
    """A tlog of GLOBAL_POSITION_INTs: (wall s, boot s) each."""
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    with open(path, "wb") as f:
        for wall, boot in pairs:
            frame = enc.global_position_int_encode(int(boot * 1000), 0, 0, 0, 0, 0, 0, 0, 0)
            f.write(struct.pack(">Q", int(wall * 1e6)) + frame.pack(enc))
    return path


def test_a_recorded_flight_tells_how_fast_its_autopilots_ran(tmp_path: Path) -> None:
    _tlog(tmp_path / "vehicle0.tlog", [(1000.0 + k, 5.0 + k) for k in range(30)])
    _tlog(tmp_path / "vehicle1.tlog", [(1000.0 + k, 5.0 + 0.5 * k) for k in range(30)])
    assert abs(autopilot_pace(tmp_path / "vehicle0.tlog") - 1.0) < 1e-6
    assert abs(slowest_pace(tmp_path) - 0.5) < 1e-6
    (tmp_path / "other").mkdir()
    rebooted = _tlog(tmp_path / "other" / "r.tlog", [(0.0, 50.0), (1.0, 51.0), (2.0, 0.5)])
    assert math.isnan(autopilot_pace(rebooted))


def test_the_launcher_repeats_the_simulators_last_word_on_running_behind(tmp_path: Path) -> None:
    log = tmp_path / "sim.log"
    assert sim_behind(log) is None  # no log at all
    log.write_text("sim: all 3 vehicle(s) ready at t = 1.0 s\n")
    assert sim_behind(log) is None
    log.write_text(
        "sim: running 1.2 s behind real time at t = 20.0 s (x)\n"
        "sim: running 11.5 s behind real time at t = 40.0 s (x)\n"
    )
    assert sim_behind(log) == "running 11.5 s behind real time at t = 40.0 s (x)"
