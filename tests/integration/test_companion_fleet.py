"""Five companion processes fly five simulated PX4s over real MAVLink and Zenoh."""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.integration.sim_helpers import fleet_config, running, wait_for
from tools.analysis.metrics import snapshot

pytestmark = pytest.mark.integration

N = 5
COMPANION = """
swarm: itest
auto_start: true
formation_altitude: 8
law: {radius: 15, comm_range: 200, v_max: 4, a_max: 3, safety_distance: 3}
mission:
  path: {kind: line, start: [0, 0], end: [60, 0], spacing: 10}
  transit_speed: 1.5
safety: {max_speed_xy: 5, safety_distance: 3}
"""


def _states(logs: list[Path]) -> list[str]:
    """Each companion's state from the last complete line of its (live) tick log."""
    out = []
    for p in logs:
        state = "none"
        if p.exists():
            text = p.read_text()
            complete = text[: text.rfind("\n") + 1].splitlines()
            if complete:
                state = json.loads(complete[-1])["state"]
        out.append(state)
    return out


def test_five_companions_form_the_circle_and_start_transit(tmp_path: Path) -> None:
    base, zbase = 34100, 47300
    cfg_file = tmp_path / "companion.yaml"
    cfg_file.write_text(COMPANION)
    fleet = fleet_config(
        base,
        vehicles=N,
        persona="px4",
        homes={"layout": "grid", "spacing": 6},
        ports={"gcs_local": None},
    )
    logs = [tmp_path / f"tick{i}.jsonl" for i in range(N)]
    procs: list[subprocess.Popen[bytes]] = []
    with running(fleet) as ft, contextlib.ExitStack() as files:
        try:
            for i in range(N):
                args = [
                    sys.executable,
                    "-m",
                    "tools.cli",
                    "companion",
                    "--config",
                    str(cfg_file),
                    "--vehicle-id",
                    str(i),
                    "--mavlink",
                    f"udpin:127.0.0.1:{base + 1000 + i}",
                    "--zenoh-listen",
                    f"tcp/127.0.0.1:{zbase + i}",
                    "--tick-log",
                    str(logs[i]),
                ]
                for j in range(N):
                    if j != i:
                        args += ["--zenoh-connect", f"tcp/127.0.0.1:{zbase + j}"]
                procs.append(
                    subprocess.Popen(
                        args,
                        stdout=subprocess.DEVNULL,
                        stderr=files.enter_context(open(tmp_path / f"c{i}.log", "wb")),
                    )
                )
            assert wait_for(lambda: all(s == "transit" for s in _states(logs)), 90.0), _states(logs)
            _check_offboard_entry(ft.fleet.tap)
            aps = [v.autopilot for v in ft.fleet.vehicles]
            pos = np.array([ap.state.pos.copy() for ap in aps])
            origin_offsets = np.array([[float(v) for v in _ned_of_home(ft, i)] for i in range(N)])
            swarm = pos[:, :2] + origin_offsets  # each vehicle's local NED → the swarm frame
            centre = swarm.mean(axis=0)
            snap = snapshot(swarm, centre, 15.0)
            assert snap.gap_cv < 0.1 and snap.radius_rms_m < 1.5, snap
            assert snap.min_separation_m > 3.0
            assert np.allclose(-pos[:, 2], 8.0, atol=1.0)  # at the formation altitude
            for p in procs:
                p.send_signal(signal.SIGTERM)
            for p in procs:
                assert p.wait(timeout=15) == 0
            # Left holding, never flying on: every vehicle switched to Hold on shutdown.
            assert wait_for(lambda: all(ap.mode.value == "hold" for ap in aps), 5.0)
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait(5)


def _ned_of_home(ft, i: int) -> tuple[float, float]:
    from swarm_common.geodesy import GeoPoint, geodetic_to_ned

    cfg = ft.fleet.cfg
    home = ft.fleet.vehicles[i].autopilot.home
    n, e, _ = geodetic_to_ned(
        home.lat_deg,
        home.lon_deg,
        home.alt_m,
        GeoPoint(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt),
    )
    return n, e


def _check_offboard_entry(tap) -> None:
    """The exact messages of the PX4 entry, as vehicle 0's autopilot received them."""
    got = tap.records(vehicle=0, direction="in")
    hb = next(r.msg for r in got if r.msg_type == "HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.get_srcComponent()) == (18, 8, 191)  # onboard computer
    assert hb.get_srcSystem() == 1  # the companion shares its vehicle's system id
    setpoints = [r for r in got if r.msg_type == "SET_POSITION_TARGET_LOCAL_NED"]
    modes = [r for r in got if r.msg_type == "COMMAND_LONG" and r.msg.command == 176]
    arms = [r for r in got if r.msg_type == "COMMAND_LONG" and r.msg.command == 400]
    assert modes and arms and setpoints
    first_mode = modes[0]
    assert (first_mode.msg.param1, first_mode.msg.param2, first_mode.msg.param3) == (1, 6, 0)
    order = {id(r): k for k, r in enumerate(got)}  # arrival order
    assert order[id(setpoints[0])] < order[id(first_mode)]  # setpoints stream before OFFBOARD …
    assert order[id(first_mode)] < order[id(arms[0])]  # … then arm
    assert {(r.msg.type_mask, r.msg.coordinate_frame) for r in setpoints} == {(0x0DC7, 1)}
    # At least the configured 20 Hz over the last 5 s of simulated time.
    end = setpoints[-1].sim_time
    recent = [r for r in setpoints if r.sim_time >= end - 5.0]
    assert len(recent) / 5.0 >= 19.0
