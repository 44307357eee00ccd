"""Companions under trouble: bad payloads, a vehicle lost in flight, a lost autopilot link
(after which the companion rejoins the flying swarm)."""

from __future__ import annotations

import contextlib
import json
import math
import signal
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from companion.bus import codec
from companion.bus.codec import StateMsg
from companion.bus.security import ZenohSecurity
from companion.bus.zenoh_bus import zenoh_config
from companion.config import ZenohConfig
from swarm_tools.analysis.metrics import snapshot
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for
from tests.integration.test_companion_fleet import (
    COMPANION,
    _ned_of_home,
    _states,
    launch,
    stop_all,
)

pytestmark = pytest.mark.integration

N = 4
HOLD_ON_LOSS = "autopilot: {on_companion_loss: hold}\n"  # a companion cut off comes back
PLAIN = ZenohSecurity(mode="plain")  # a stranger's payloads must reach the decoder


def _swarm_xy(ft) -> np.ndarray:
    """Every vehicle's horizontal position in the swarm frame."""
    return np.array(
        [v.autopilot.state.pos[:2] + np.array(_ned_of_home(ft, v.index)) for v in ft.fleet.vehicles]
    )


def test_bad_payloads_a_lost_vehicle_and_a_lost_link(tmp_path: Path, ports: PortBlock) -> None:
    cfg_file = tmp_path / "companion.yaml"
    cfg_file.write_text(COMPANION.replace("swarm: itest", "swarm: rtest") + HOLD_ON_LOSS)
    fleet = fleet_config(
        ports,
        vehicles=N,
        persona="px4",
        homes={"layout": "grid", "spacing": 6},
        ports={"gcs_local": None},
        params={"COM_OBL_RC_ACT": 5},
    )
    with running(fleet) as ft, contextlib.ExitStack() as stack:
        procs, logs = launch(N, ports, cfg_file, tmp_path, stack, secure=False)
        try:
            assert wait_for(lambda: all(s in ("form", "transit") for s in _states(logs)), 60.0), (
                _states(logs)
            )

            # 1. Bad payloads on the state keys: rejected, counted, and the flight goes on.
            status: dict[int, dict] = {}
            lock = threading.Lock()
            entry = [f"tcp/127.0.0.1:{ports.zenoh}"]  # one companion: the rest by its gossip
            plain = ZenohConfig(connect=entry, gossip="on", security=PLAIN)
            session = zenoh.open(zenoh_config(plain, "operator", "rtest"))
            stack.callback(session.close)

            def on_status(sample) -> None:
                with lock:
                    status[int(str(sample.key_expr).rsplit("/", 1)[1])] = json.loads(
                        sample.payload.to_bytes()
                    )

            sub = session.declare_subscriber("swarm/rtest/status/*", on_status)
            stack.callback(sub.undeclare)
            # Keys of ids nobody flies, so no real state overwrites them before a tick reads.
            far = (0.0, 290.0, -8.0)  # well-formed, in the operating area, beyond Rc
            good = StateMsg(9, 99, 10, 0.0, far, (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, 0)
            older = StateMsg(9, 99, 5, 0.0, far, (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, 0)
            away = StateMsg(6, 99, 1, 0.0, (2800.0, 0.0, -8.0), (0.0,) * 3, 0.0, 0.0, 0, 0, 0)
            nan = codec.encode(good).replace(struct.pack("<f", -8.0), struct.pack("<f", math.nan))
            sequence = [
                ("swarm/rtest/state/7", b"\x00garbage"),
                ("swarm/rtest/state/7", b"x" * 4096),
                ("swarm/rtest/state/7", nan),
                ("swarm/rtest/state/8", codec.encode(good)),  # says it is vehicle 9
                ("swarm/rtest/state/x", codec.encode(good)),
                ("swarm/rtest/state/9", codec.encode(good)),
                ("swarm/rtest/state/9", codec.encode(older)),  # replayed sequence
                ("swarm/rtest/state/6", codec.encode(away)),  # far outside the operating area
            ]
            # Speak once we hear companion 0: then our session is part of the swarm.
            assert wait_for(lambda: 0 in status, 10.0)
            for key, payload in sequence:
                session.put(key, payload)
                time.sleep(0.15)  # a few ticks apart: the bus keeps only the newest per key

            def rejects() -> dict:
                with lock:
                    return dict(status.get(0, {}).get("rejects", {}))

            wanted = {
                "reject_size",
                "reject_oversize",
                "reject_non_finite",
                "reject_id_mismatch",
                "reject_key",
                "reject_replayed",
                "reject_outside_area",
            }
            assert wait_for(lambda: wanted <= set(rejects()), 10.0), rejects()
            assert _states(logs)[0] in ("form", "transit")

            # 2. Vehicle 3 is lost in flight (motors and companion): the others re-space.
            procs[3].kill()
            ft.call(lambda: ft.fleet.inject(3, "motor_failure", True))

            def respaced() -> bool:
                xy = ft.call(lambda: _swarm_xy(ft))[:3]
                snap = snapshot(xy, xy.mean(axis=0), 15.0)
                return snap.gap_cv < 0.1 and snap.radius_rms_m < 1.5

            assert wait_for(respaced, 30.0)

            # 3. Vehicle 0's autopilot link is cut: its companion stops commanding and the
            #    autopilot falls back to Hold (COM_OBL_RC_ACT = 5) after COM_OF_LOSS_T.
            ft.call(lambda: ft.fleet.inject(0, "link_loss", True, 1.0))
            ap0 = ft.fleet.vehicles[0].autopilot
            assert wait_for(lambda: _states(logs)[0] == "connect", 10.0)
            assert wait_for(lambda: ap0.mode.value == "hold", 5.0)
            ft.call(lambda: ft.fleet.inject(0, "link_loss", False))
            # Back, in the air, with the swarm flying: it takes its vehicle back and rejoins.
            assert wait_for(lambda: _states(logs)[0] in ("form", "transit"), 15.0), _states(logs)
            assert wait_for(lambda: ap0.mode.value == "offboard", 10.0)
        finally:
            stop_all(procs)


def test_neighbours_gone_silent_end_in_hold_and_heard_again_resume(
    tmp_path: Path, ports: PortBlock
) -> None:
    cfg_file = tmp_path / "companion.yaml"
    # A long lease: the others stay "alive" while silent, so only staleness can tell.
    cfg_file.write_text(
        COMPANION.replace("swarm: itest", "swarm: stest").replace(
            "zenoh: {security: {mode: plain}}", "zenoh: {lease_ms: 20000}"
        )
        + HOLD_ON_LOSS
    )
    fleet = fleet_config(
        ports,
        vehicles=3,
        persona="px4",
        homes={"layout": "grid", "spacing": 6},
        ports={"gcs_local": None},
        params={"COM_OBL_RC_ACT": 5},
    )
    with running(fleet) as ft, contextlib.ExitStack() as stack:
        procs, logs = launch(3, ports, cfg_file, tmp_path, stack)
        try:
            assert wait_for(lambda: all(s in ("form", "transit") for s in _states(logs)), 60.0), (
                _states(logs)
            )
            for p in procs[1:]:
                p.send_signal(signal.SIGSTOP)  # frozen: no state, but their presence lingers
            stack.callback(
                lambda: [p.send_signal(signal.SIGCONT) for p in procs[1:] if p.poll() is None]
            )
            assert wait_for(lambda: _states(logs)[0] == "hold", 10.0), _states(logs)
            ap0 = ft.fleet.vehicles[0].autopilot
            assert wait_for(lambda: ap0.mode.value == "hold", 3.0)  # the autopilot's own hold
            text = logs[0].read_text()
            ticks = [json.loads(x) for x in text[: text.rfind("\n") + 1].splitlines()]
            stops = [r for r in ticks if r["action"] == "stop"]
            assert stops and all("no fresh neighbour" in r["reasons"] for r in stops)
            assert stops[0]["cmd_out"] == [0.0, 0.0, 0.0]  # zero velocity first, then hold
            assert "safety: data not trustworthy" in (tmp_path / "c0.log").read_text()
            for p in procs[1:]:
                p.send_signal(signal.SIGCONT)
            # Heard again: the safety hold resumes by itself (safety.resume_after), no operator.
            flying = ("form", "transit", "arrived")
            assert wait_for(lambda: _states(logs)[0] in flying, 20.0), _states(logs)
            assert "data trustworthy again" in (tmp_path / "c0.log").read_text()
            assert wait_for(lambda: ap0.mode.value == "offboard", 10.0)
        finally:
            for p in procs[1:]:
                if p.poll() is None:
                    p.send_signal(signal.SIGCONT)
            stop_all(procs)
