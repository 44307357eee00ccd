"""Five companion processes fly five simulated PX4s over real MAVLink and Zenoh (two of them
through the MAVSDK driver); three fly ArduCopters."""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from pymavlink import mavutil

from swarm_tools.analysis.metrics import snapshot
from swarm_tools.keys import ensure_keys
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for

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
zenoh: {security: {mode: plain}}  # made tls by launch(), which hands out the keys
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


def launch(
    n: int,
    ports: PortBlock,
    cfg_file: Path,
    tmp_path: Path,
    files: contextlib.ExitStack,
    secure: bool = True,
    configs: dict[int, Path] | None = None,
) -> tuple[list[subprocess.Popen[bytes]], list[Path]]:
    """Start one companion process per vehicle, meshed over Zenoh on loopback: with mutual
    TLS and access control (keys made in ``tmp_path``), or plain where a test needs it.
    ``configs`` gives some vehicles a config file of their own (the same swarm)."""
    logs = [tmp_path / f"tick{i}.jsonl" for i in range(n)]
    keys = tmp_path / "keys"
    if secure:
        swarm = yaml.safe_load(cfg_file.read_text())["swarm"]
        ensure_keys(keys, swarm, list(range(n)))
    procs = []
    for i in range(n):
        args = [
            sys.executable,
            "-m",
            "swarm_tools.cli",
            "companion",
            "--config",
            str((configs or {}).get(i, cfg_file)),
            "--vehicle-id",
            str(i),
            "--mavlink",
            f"udpin:127.0.0.1:{ports.api_remote + i}",
            "--zenoh-listen",
            f"tcp/127.0.0.1:{ports.zenoh + i}",
            "--tick-log",
            str(logs[i]),
            "--tlog",
            str(tmp_path / f"vehicle{i}.tlog"),
        ]
        args += [
            a
            for j in range(n)
            if j != i
            for a in ("--zenoh-connect", f"tcp/127.0.0.1:{ports.zenoh + j}")
        ]
        if secure:
            args += ["--keys", str(keys), "--vehicles", str(n)]
        err = files.enter_context(open(tmp_path / f"c{i}.log", "wb"))  # noqa: SIM115 (the stack closes it)
        procs.append(subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=err))
    return procs, logs


def stop_all(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


MAVSDK = (3, 4)
"""The vehicles whose companions fly through MAVSDK's plugins instead of our pymavlink link."""


def test_five_companions_form_the_circle_and_start_transit_two_through_mavsdk(
    tmp_path: Path, ports: PortBlock
) -> None:
    """Five companions fly five simulated PX4s, vehicles 3 and 4 through the MAVSDK driver
    (two flights of the same case before, one per driver): each driver's own setpoint
    stream, the ring, and every companion's stop in Hold."""
    cfg_file = tmp_path / "companion.yaml"
    cfg_file.write_text(COMPANION)
    sdk_file = tmp_path / "companion_mavsdk.yaml"
    sdk_file.write_text(COMPANION + "autopilot: {driver: mavsdk, yaw: velocity}\n")
    fleet = fleet_config(
        ports,
        vehicles=N,
        persona="px4",
        homes={"layout": "grid", "spacing": 6},
        ports={"gcs_local": None},
    )
    with running(fleet) as ft, contextlib.ExitStack() as files:
        configs = dict.fromkeys(MAVSDK, sdk_file)
        procs, logs = launch(N, ports, cfg_file, tmp_path, files, configs=configs)
        try:
            states_ok = wait_for(lambda: all(s == "transit" for s in _states(logs)), 120.0)
            assert states_ok, _states(logs)
            _check_offboard_entry(ft.fleet.tap)
            # MAVSDK's own setpoint stream: velocity with yaw (type_mask 2503), LOCAL_NED.
            for v in MAVSDK:
                got = ft.fleet.tap.records(vehicle=v, direction="in")
                masks = {
                    (r.msg.type_mask, r.msg.coordinate_frame)
                    for r in got
                    if r.msg_type == "SET_POSITION_TARGET_LOCAL_NED"
                }
                assert masks == {(0x09C7, 1)}, (v, masks)
            _check_ring_then_stop_holding(ft, procs)
        finally:
            stop_all(procs)


def _check_ring_then_stop_holding(ft, procs: list[subprocess.Popen[bytes]]) -> None:
    """The five form a ring at the formation altitude; on SIGTERM each exits 0 and leaves
    its vehicle in Hold, never flying on its last setpoint."""
    aps = [v.autopilot for v in ft.fleet.vehicles]
    pos = np.array([ap.state.pos.copy() for ap in aps])
    swarm = pos[:, :2] + np.array([_ned_of_home(ft, i) for i in range(N)])
    snap = snapshot(swarm, swarm.mean(axis=0), 15.0)
    assert snap.gap_cv < 0.1 and snap.radius_rms_m < 1.5, snap
    assert snap.min_separation_m > 3.0
    assert np.allclose(-pos[:, 2], 8.0, atol=1.0)  # at the formation altitude
    procs[0].send_signal(signal.SIGHUP)  # its terminal went away: it flies on
    assert not wait_for(lambda: procs[0].poll() is not None, 1.0)
    assert aps[0].mode.value == "offboard" and aps[0].armed
    for p in procs:
        p.send_signal(signal.SIGTERM)
    for p in procs:
        assert p.wait(timeout=15) == 0
    assert wait_for(lambda: all(ap.mode.value == "hold" for ap in aps), 5.0)


def test_three_companions_fly_arducopter(tmp_path: Path, ports: PortBlock) -> None:
    cfg_file = tmp_path / "companion.yaml"
    cfg_file.write_text(COMPANION.replace("swarm: itest", "swarm: aptest"))
    fleet = fleet_config(
        ports,
        vehicles=3,
        persona="ardupilot",
        ready_after=2.0,
        homes={"layout": "grid", "spacing": 6},
        ports={"gcs_local": None},
    )
    with running(fleet) as ft, contextlib.ExitStack() as files:
        procs, logs = launch(3, ports, cfg_file, tmp_path, files)
        try:
            assert wait_for(lambda: all(s == "transit" for s in _states(logs)), 90.0), _states(logs)
            got = ft.fleet.tap.records(vehicle=0, direction="in", msg_type="COMMAND_LONG")
            sequence = [
                (r.msg.command, r.msg.param2 if r.msg.command == 176 else r.msg.param7)
                for r in got
                if r.msg.command in (176, 400, 22)
            ]
            first = {
                cmd: sequence.index(next(x for x in sequence if x[0] == cmd))
                for cmd in (176, 400, 22)
            }
            assert first[176] < first[400] < first[22]  # GUIDED, arm, take off
            assert (176, 4.0) in sequence and (22, 8.0) in sequence  # GUIDED = 4; height 8 m
            assert ft.fleet.vehicles[0].autopilot.mode.value == "offboard"  # still GUIDED
            stop_all(procs)  # the tlog is complete once its companion has exited
            tlog = mavutil.mavlink_connection(str(tmp_path / "vehicle0.tlog"))
            kinds = {m.get_type() for m in iter(lambda: tlog.recv_match(blocking=False), None)}
            tlog.close()
            assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "COMMAND_ACK"} <= kinds
        finally:
            stop_all(procs)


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
    # A steady stream over the last 5 s of simulated time: at least 15 of the configured
    # 20 a second (a loaded machine delays ticks; the rate itself is the benchmark's).
    end = setpoints[-1].sim_time
    recent = [r for r in setpoints if r.sim_time >= end - 5.0]
    assert len(recent) / 5.0 >= 15.0
