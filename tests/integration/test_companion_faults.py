"""Faults real swarms meet, over real processes: a companion killed mid-transit (its vehicle
stays an obstacle, then the restarted companion rejoins), a frozen companion, a vehicle
disarmed in flight, one after another in one flight. The separation between every pair of
vehicles is watched throughout."""

from __future__ import annotations

import contextlib
import itertools
import json
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for
from tests.integration.test_companion_fleet import _ned_of_home, _states, launch, stop_all

pytestmark = pytest.mark.integration

N = 5
SAFETY = 3.0
COMPANION = f"""
swarm: ftest
auto_start: true
formation_altitude: 8
law: {{radius: 15, comm_range: 200, v_max: 4, a_max: 3, safety_distance: {SAFETY}}}
mission:
  path: {{kind: line, start: [0, 0], end: [50, 0], spacing: 10}}  # 20 s left after step 4
  transit_speed: 1.5
safety: {{max_speed_xy: 5, safety_distance: {SAFETY}}}
ring_grace: 3
zenoh: {{lease_ms: 1000}}
autopilot: {{on_companion_loss: hold}}  # a killed or frozen one may come back to its vehicle
"""


class Separation:
    """Samples every vehicle's true position from the simulator (10 Hz) in a thread and
    keeps the smallest distance between any two flying ones."""

    def __init__(self, ft) -> None:
        self.ft = ft
        self.min_m = np.inf
        self.pair: tuple[int, int] = (-1, -1)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _positions(self) -> np.ndarray:
        vs = self.ft.fleet.vehicles
        return np.array(
            [
                v.autopilot.state.pos + np.array([*_ned_of_home(self.ft, v.index)[:2], 0.0])
                for v in vs
            ]
        )

    def _run(self) -> None:
        while not self._stop.wait(0.1):
            xyz = self.ft.call(self._positions)
            for i, j in itertools.combinations(range(len(xyz)), 2):
                if min(-xyz[i, 2], -xyz[j, 2]) < 2.0:  # on the ground, or leaving it
                    continue
                d = float(np.linalg.norm(xyz[i] - xyz[j]))
                if d < self.min_m:
                    self.min_m, self.pair = d, (i, j)

    def __enter__(self) -> Separation:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)


def _last(log: Path) -> dict:
    text = log.read_text()
    return json.loads(text[: text.rfind("\n") + 1].splitlines()[-1])


def _restart(i: int, procs: list, args: list[list[str]], tmp_path: Path, stack) -> None:
    err = stack.enter_context(open(tmp_path / f"c{i}.restart.log", "wb"))  # noqa: SIM115
    procs[i] = subprocess.Popen(args[i], stdout=subprocess.DEVNULL, stderr=err)


def test_killed_companion_is_avoided_then_rejoins_frozen_one_recovers_disarmed_one_lands(
    tmp_path: Path, ports: PortBlock
) -> None:
    """Three faults in one flight of five, one after the other: (1) a companion SIGKILLed
    mid-transit leaves its vehicle hovering in hold, the ring flies on around it and, (2)
    restarted, it rejoins; (3) a companion frozen 5 s is held by its autopilot's failsafe,
    then takes its vehicle back; (4) a vehicle force-disarmed in flight is reported
    ``landed`` ("disarmed in flight") and the others arrive. No two vehicles above 2 m come
    closer than the safety distance from take-off to arrival. (Steps 1-3 and step 4 were two
    flights of the same set-up; one flight asserts both.)"""
    cfg_file = tmp_path / "companion.yaml"
    cfg_file.write_text(COMPANION)
    fleet = fleet_config(ports, vehicles=N, persona="px4", homes={"layout": "grid", "spacing": 6},
        ports={"gcs_local": None}, params={"COM_OBL_RC_ACT": 5},  # offboard lost: hold
    )  # fmt: skip
    with running(fleet) as ft, contextlib.ExitStack() as stack:
        procs, logs = launch(N, ports, cfg_file, tmp_path, stack)
        args = [list(p.args) for p in procs]
        stack.callback(lambda: stop_all(procs))
        with Separation(ft) as sep:
            assert wait_for(lambda: all(s == "transit" for s in _states(logs)), 90.0), _states(logs)
            # 1. SIGKILL one companion mid-transit: its vehicle hovers, the ring flies on
            #    around it, never closer than the safety distance.
            procs[2].kill()
            procs[2].wait(5)
            assert wait_for(lambda: ft.fleet.vehicles[2].autopilot.mode.value == "hold", 10.0)
            time.sleep(8.0)
            assert sep.min_m >= SAFETY - 0.3, (sep.min_m, sep.pair)
            # 2. Restart it: the vehicle is in the air, so it rejoins the flying swarm.
            _restart(2, procs, args, tmp_path, stack)
            assert wait_for(lambda: _states(logs)[2] in ("form", "transit"), 30.0), _states(logs)
            assert wait_for(lambda: ft.fleet.vehicles[2].autopilot.mode.value == "offboard", 10.0)
            # 3. Freeze another companion for 5 s, then let it go on: it comes back.
            procs[4].send_signal(signal.SIGSTOP)
            time.sleep(5.0)
            procs[4].send_signal(signal.SIGCONT)
            ap4 = ft.fleet.vehicles[4].autopilot
            assert wait_for(lambda: ap4.mode.value == "hold", 1.0)  # its failsafe held it
            assert wait_for(lambda: ap4.mode.value == "offboard", 15.0)  # taken back
            assert wait_for(lambda: _states(logs)[4] in ("transit", "arrived"), 30.0)
            # 4. Force-disarm a third vehicle in flight: reported landed, avoided as it falls.
            flight = ft.fleet.vehicles[1].autopilot.flight
            ft.call(lambda: flight.request_arm(False, forced=True))
            assert wait_for(lambda: _states(logs)[1] == "landed", 5.0), _states(logs)
            assert "disarmed in flight" in (tmp_path / "c1.log").read_text()
            # The mission ends with every other vehicle arrived.
            others = (0, 2, 3, 4)
            assert wait_for(lambda: all(_states(logs)[i] == "arrived" for i in others), 120.0), (
                _states(logs)
            )
        assert sep.min_m >= SAFETY - 0.3, (sep.min_m, sep.pair)
        assert "rejoining the swarm" in (tmp_path / "c2.restart.log").read_text()
