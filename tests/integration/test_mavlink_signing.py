"""MAVLink 2 signing over real UDP: the simulator refuses unsigned commands on every signed
link (the GCS link too), accepts signed ones, handles SETUP_SIGNING; a signed companion flies."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sim_bridge.autopilot import Autopilot
from swarm_common.mavlink_signing import carried_signature
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import (
    client,
    command,
    fleet_config,
    recv,
    running,
    send_velocity,
    wait_for,
)
from tests.integration.test_companion_fleet import COMPANION, _states, launch, stop_all

pytestmark = pytest.mark.integration

ARM, DO_SET_MODE, SET_MESSAGE_INTERVAL = 400, 176, 511
FORCE = 21196
PX4_POSITION = (1, 3, 0)  # DO_SET_MODE params: custom, POSCTL (it boots in HOLD)


def _keys(tmp_path: Path, n: int) -> tuple[str, list[bytes]]:
    keys = []
    for i in range(n):
        key = bytes((i * 32 + j + 1) % 256 for j in range(32))
        path = tmp_path / f"vehicle{i}.mavlink.key"
        path.write_text(key.hex() + "\n")
        path.chmod(0o600)
        keys.append(key)
    return str(tmp_path / "vehicle{id}.mavlink.key"), keys


def _sign(conn: Any, key: bytes, link_id: int = 7) -> None:
    conn.setup_signing(key, sign_outgoing=True, link_id=link_id)


def _unsign(conn: Any) -> None:
    conn.mav.signing.sign_outgoing = False  # still verifying what comes in


def test_unsigned_arm_disarm_and_mode_are_refused_and_signed_ones_accepted(
    tmp_path: Path, ports: PortBlock
) -> None:
    pattern, keys = _keys(tmp_path, 1)
    cfg = fleet_config(ports, vehicles=1, persona="px4", signing={"key": pattern})
    with running(cfg) as ft, client(ports.api_remote) as api, client(ports.gcs_remote) as gcs:
        ap: Autopilot = ft.fleet.vehicles[0].autopilot
        hb = recv(api, "HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == 1)
        assert hb is not None and carried_signature(hb)  # the simulator signs what it sends
        assert wait_for(lambda: ap.ready, 5.0)
        assert recv(gcs, "HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == 1) is not None

        for conn in (api, gcs):  # unsigned: no answer, nothing done, counted
            assert command(conn, 1, ARM, 1, timeout=1.0) is None
            assert command(conn, 1, DO_SET_MODE, *PX4_POSITION, timeout=0.5) is None
            conn.mav.set_mode_send(1, 1, 3 << 16)
        assert wait_for(lambda: ap.counters["unsigned_refused"] >= 6, 2.0)
        assert not ap.armed and ap.mode.value == "hold" and ap.counters["ack_0"] == 0

        _sign(api, keys[0])
        assert command(api, 1, ARM, 1) == mav.MAV_RESULT_ACCEPTED
        assert ap.armed
        assert command(api, 1, DO_SET_MODE, *PX4_POSITION) == mav.MAV_RESULT_ACCEPTED
        assert wait_for(lambda: ap.mode.value == "position", 2.0)
        ack = recv(api, "HEARTBEAT", 2.0, lambda m: m.get_srcSystem() == 1)
        assert ack.get_signed()  # verified with the key by the client's own pymavlink

        # The GCS port: an unsigned force-disarm is refused (the attack that dropped a
        # vehicle 10 m), a badly signed one too; a signed one is obeyed.
        assert command(gcs, 1, ARM, 0, FORCE, timeout=1.0) is None
        _sign(gcs, bytes(32 * [5]))
        assert command(gcs, 1, ARM, 0, FORCE, timeout=1.0) is None
        assert ap.armed and ap.counters["bad_signature"] >= 1
        _sign(gcs, keys[0], link_id=8)
        assert command(gcs, 1, ARM, 0, FORCE) == mav.MAV_RESULT_ACCEPTED
        assert not ap.armed


def test_unsigned_links_and_the_allow_list_are_the_exceptions(
    tmp_path: Path, ports: PortBlock
) -> None:
    """ArduPilot: RADIO_STATUS unsigned anywhere; a link where signing is not required
    (here the GCS link, like its USB channel 0) takes unsigned commands."""
    pattern, _ = _keys(tmp_path, 1)
    cfg = fleet_config(
        ports, vehicles=1, persona="ardupilot", signing={"key": pattern, "unsigned_links": ["gcs"]}
    )
    with running(cfg) as ft, client(ports.api_remote) as api, client(ports.gcs_remote) as gcs:
        ap: Autopilot = ft.fleet.vehicles[0].autopilot
        assert wait_for(lambda: ap.ready, 5.0)
        assert recv(api, "HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == 1) is not None
        assert command(api, 1, SET_MESSAGE_INTERVAL, 33, 1e5, timeout=1.0) is None
        refused = ap.counters["unsigned_refused"]
        rx = ap.counters["rx"]
        api.mav.radio_status_send(200, 190, 90, 20, 20, 0, 0)
        assert wait_for(lambda: ap.counters["rx"] > rx, 2.0)
        assert ap.counters["unsigned_refused"] == refused
        assert recv(gcs, "HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == 1) is not None
        assert command(gcs, 1, SET_MESSAGE_INTERVAL, 33, 1e5) == mav.MAV_RESULT_ACCEPTED


def test_setup_signing_sets_the_key_not_while_armed_and_a_signed_zero_key_clears_it(
    ports: PortBlock,
) -> None:
    key = bytes(range(100, 132))
    cfg = fleet_config(ports, vehicles=1, persona="px4", ports={"gcs_local": None})
    with running(cfg) as ft, client(ports.api_remote) as api:
        ap: Autopilot = ft.fleet.vehicles[0].autopilot
        assert wait_for(lambda: ap.ready, 5.0)
        assert recv(api, "HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == 1) is not None
        api.mav.setup_signing_send(1, 1, list(key), 0)  # no key yet: taken unsigned
        assert wait_for(lambda: ap.counters["signing_key_set"] == 1, 2.0)
        assert command(api, 1, ARM, 1, timeout=1.0) is None
        assert ap.counters["unsigned_refused"] >= 1
        _sign(api, key)
        assert command(api, 1, ARM, 1) == mav.MAV_RESULT_ACCEPTED
        api.mav.setup_signing_send(1, 1, [0] * 32, 0)
        assert wait_for(lambda: ap.counters["setup_signing_refused_armed"] == 1, 2.0)
        assert command(api, 1, ARM, 0) == mav.MAV_RESULT_ACCEPTED
        _unsign(api)
        api.mav.setup_signing_send(1, 1, [0] * 32, 0)  # unsigned: cannot switch it off
        send_velocity(api, 1, 0, 0, 0)
        assert wait_for(lambda: ap.counters["unsigned_refused"] >= 3, 2.0)
        _sign(api, key, link_id=9)
        api.mav.setup_signing_send(1, 1, [0] * 32, 0)
        assert wait_for(lambda: ap.counters["signing_disabled"] == 1, 2.0)
        api.mav.signing.secret_key = None  # signing off on both sides
        api.mav.signing.sign_outgoing = False
        assert command(api, 1, ARM, 1) == mav.MAV_RESULT_ACCEPTED


def test_signed_companions_fly(tmp_path: Path, ports: PortBlock) -> None:
    n = 3
    pattern, _ = _keys(tmp_path, n)
    cfg_file = tmp_path / "companion.yaml"
    cfg_file.write_text(COMPANION + f"autopilot: {{signing_key: '{pattern}'}}\n")
    fleet = fleet_config(ports, vehicles=n, persona="px4", homes={"layout": "grid", "spacing": 6},
        ports={"gcs_local": None}, signing={"key": pattern},
    )  # fmt: skip
    with running(fleet) as ft, contextlib.ExitStack() as files:
        procs, logs = launch(n, ports, cfg_file, tmp_path, files)
        try:
            assert wait_for(lambda: all(s == "transit" for s in _states(logs)), 90.0), _states(logs)
            for v in ft.fleet.vehicles:
                c = v.autopilot.counters
                assert c["unsigned_refused"] == 0 and c["bad_signature"] == 0, c
                assert v.signing.on and v.signing.link("api").goodsig_count > 100
                assert v.autopilot.armed and v.autopilot.mode.value == "offboard"
        finally:
            stop_all(procs)
