"""The simulator over real UDP with a pymavlink client: flights, refusals, failsafes, targets."""

from __future__ import annotations

import math
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_common.geodesy import geodetic_to_ned
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import (
    LAND_FAST,
    NAN,
    client,
    command,
    fleet_config,
    recv,
    running,
    send_velocity,
    stream_velocity,
    wait_for,
)

pytestmark = pytest.mark.integration


def _local(conn, sysid: int):
    return recv(conn, "LOCAL_POSITION_NED", 3.0, lambda m: m.get_srcSystem() == sysid)


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_pymavlink_flight_follows_velocity_setpoints(persona: str, ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona=persona, params=LAND_FAST[persona])
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        if persona == "ardupilot":  # streams only once asked, like a real ArduCopter
            gcs.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 20, 1)
        assert wait_for(lambda: ft.fleet.vehicles[0].autopilot.ready, 5.0)
        if persona == "px4":
            send_velocity(gcs, 1, 0, 0, 0)  # proof of life before OFFBOARD
            assert command(gcs, 1, 176, 1, 6, 0) == mav.MAV_RESULT_ACCEPTED
            assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
        else:
            assert command(gcs, 1, 176, 1, 4, 0) == mav.MAV_RESULT_ACCEPTED  # GUIDED
            assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
            assert command(gcs, 1, 22, 0, 0, 0, 0, 0, 0, 5.0) == mav.MAV_RESULT_ACCEPTED
        # Climb (PX4 by velocity, ArduPilot by its takeoff), then fly north at 3 m/s.
        ap = ft.fleet.vehicles[0].autopilot
        climb = (0.0, 0.0, -2.0 if persona == "px4" else 0.0)
        stream_velocity(
            gcs,
            1,
            climb,
            10.0,
            until=lambda: ap.state.pos[2] < -4.5 and ap.mode.value == "offboard",
        )
        assert ap.state.pos[2] < -4.5
        hb = recv(gcs, "HEARTBEAT", 2.0, lambda m: m.get_srcSystem() == 1)
        assert hb.custom_mode == (393216 if persona == "px4" else 4)
        samples = stream_velocity(gcs, 1, (3.0, 0.0, 0.0), 4.0)
        late = [m for m in samples if m.time_boot_ms >= samples[-1].time_boot_ms - 2000]
        speed = (late[-1].x - late[0].x) / ((late[-1].time_boot_ms - late[0].time_boot_ms) / 1000.0)
        assert speed == pytest.approx(3.0, abs=0.2)
        assert late[-1].vx == pytest.approx(3.0, abs=0.1)
        # A command beyond the model's limits is flown at the limit.
        fast = stream_velocity(gcs, 1, (0.0, 40.0, 0.0), 5.0)
        assert math.hypot(fast[-1].vx, fast[-1].vy) == pytest.approx(12.0, abs=0.3)
        assert command(gcs, 1, 21) == mav.MAV_RESULT_ACCEPTED
        assert wait_for(lambda: not ft.fleet.vehicles[0].autopilot.armed, 25.0)
        assert ft.fleet.vehicles[0].autopilot.state.on_ground


@pytest.mark.parametrize(("persona", "refused"), [("px4", 1), ("ardupilot", 4)])
def test_exact_results_of_refused_commands_while_booting(
    persona: str, refused: int, ports: PortBlock
) -> None:
    cfg = fleet_config(
        ports, vehicles=1, persona=persona, ready_after=60.0
    )  # not ready in this test
    with running(cfg), client(ports.api_remote) as gcs:
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        assert command(gcs, 1, 400, 1) == refused  # arming checks fail: no GPS fix yet
        mode = (1, 6, 0) if persona == "px4" else (1, 4, 0)
        assert command(gcs, 1, 176, *mode) == refused  # no OFFBOARD / GUIDED without a position
        assert command(gcs, 1, 400, NAN) == mav.MAV_RESULT_DENIED  # NaN where a value is needed
        assert command(gcs, 1, 31337) == mav.MAV_RESULT_UNSUPPORTED
        assert command(gcs, 1, 176, 1, 99, 0) == mav.MAV_RESULT_DENIED  # no such mode


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_exact_results_of_refused_commands_once_ready(persona: str, ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona=persona, ready_after=0.5)
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        assert wait_for(lambda: ft.fleet.vehicles[0].autopilot.ready, 5.0)
        if persona == "px4":
            # Ready, but no setpoint streamed: PX4 refuses OFFBOARD for want of proof of life.
            assert command(gcs, 1, 176, 1, 6, 0) == mav.MAV_RESULT_TEMPORARILY_REJECTED
        else:
            # ArduCopter takes off only armed, landed and in GUIDED.
            assert command(gcs, 1, 22, 0, 0, 0, 0, 0, 0, 5.0) == mav.MAV_RESULT_FAILED
        assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
        assert command(gcs, 1, 400, 0) == mav.MAV_RESULT_ACCEPTED  # disarm on the ground


def test_px4_offboard_loss_failsafe_after_com_of_loss_t(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="px4", params={"COM_OBL_RC_ACT": 5})
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        assert wait_for(lambda: ap.ready, 5.0)
        stream_velocity(gcs, 1, (0, 0, -1.0), 0.5)
        assert command(gcs, 1, 176, 1, 6, 0) == mav.MAV_RESULT_ACCEPTED
        assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
        stream_velocity(gcs, 1, (0, 0, -1.0), 2.0)  # then the stream stops
        hb = recv(gcs, "HEARTBEAT", 5.0, lambda m: m.custom_mode != 393216)
        assert hb is not None and hb.custom_mode == 50593792  # AUTO.LOITER (COM_OBL_RC_ACT = 5)
        # Timed at the source, in simulated time: the switch comes COM_OF_LOSS_T (1 s) after
        # the last setpoint, within one physics step.
        last = ft.call(lambda: ap.last_setpoint)
        switch = next(
            r.sim_time
            for r in ft.fleet.tap.records(0, "out", "HEARTBEAT", "api")
            if r.msg.custom_mode == 50593792 and r.sim_time > last
        )
        assert 1.0 <= switch - last <= 1.0 + ft.fleet.dt + 1e-9
        assert ap.counters["offboard_loss_failsafe"] == 1


def test_ardupilot_guid_timeout_zeroes_velocity(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="ardupilot", params={"GUID_TIMEOUT": 1.0})
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        assert recv(gcs, "HEARTBEAT", 5.0) is not None  # a udpin client sends to whom it heard
        assert wait_for(lambda: ap.ready, 5.0)
        gcs.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 20, 1)
        assert command(gcs, 1, 176, 1, 4, 0) == mav.MAV_RESULT_ACCEPTED
        assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
        assert command(gcs, 1, 22, 0, 0, 0, 0, 0, 0, 3.0) == mav.MAV_RESULT_ACCEPTED
        # ArduCopter ignores targets until its GUIDED takeoff is complete.
        assert wait_for(lambda: ap.mode.value == "offboard" and ap.state.pos[2] < -2.85, 10.0)
        stream_velocity(gcs, 1, (2.0, 0, 0), 2.0)
        assert ap.state.vel[0] > 1.5
        assert wait_for(lambda: abs(ap.state.vel[0]) < 0.1, 4.0)  # stopped by GUID_TIMEOUT
        hb = recv(gcs, "HEARTBEAT", 2.0)
        assert hb.custom_mode == 4  # still GUIDED
        assert ap.counters["guided_timeout"] == 1


def test_only_the_addressed_vehicle_acts_when_two_share_a_link(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=2, persona="px4")
    with running(cfg) as ft, client(ports.gcs_remote) as gcs:  # the GCS port hears both vehicles
        heard = set()
        for _ in range(40):
            hb = recv(gcs, "HEARTBEAT", 1.0)
            if hb is not None:
                heard.add(hb.get_srcSystem())
            if heard == {1, 2}:
                break
        assert heard == {1, 2}
        assert wait_for(lambda: all(v.autopilot.ready for v in ft.fleet.vehicles), 5.0)
        assert command(gcs, 2, 400, 1) == mav.MAV_RESULT_ACCEPTED
        v1, v2 = (v.autopilot for v in ft.fleet.vehicles)
        assert v2.armed
        # Vehicle 1 heard the same datagram (the client sends to every vehicle it hears); it
        # may be handled a moment after vehicle 2's ACK came back, so await it.
        assert wait_for(lambda: v1.counters["ignored_other_target"] >= 1, 2.0)
        assert not v1.armed  # received the command, and ignored it


def test_gcs_port_sees_every_vehicle_heartbeat_and_position(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=4, persona="px4", homes={"layout": "circle", "radius": 10})
    with running(cfg), client(ports.gcs_remote) as gcs:
        seen_hb, seen_pos = set(), {}
        for _ in range(200):
            m = recv(gcs, ["HEARTBEAT", "GLOBAL_POSITION_INT"], 1.0)
            if m is None:
                continue
            if m.get_type() == "HEARTBEAT":
                seen_hb.add(m.get_srcSystem())
            else:
                seen_pos[m.get_srcSystem()] = (m.lat, m.lon)
            if len(seen_hb) == 4 and len(seen_pos) == 4:
                break
        assert seen_hb == {1, 2, 3, 4}
        assert set(seen_pos) == {1, 2, 3, 4}
        assert len(set(seen_pos.values())) == 4  # distinct homes


def test_bad_input_is_counted_and_never_moves_a_vehicle(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="px4")
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        assert wait_for(lambda: ap.ready, 5.0)
        send_velocity(gcs, 1, 0, 0, 0)
        assert command(gcs, 1, 176, 1, 6, 0) == mav.MAV_RESULT_ACCEPTED
        assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        target = ("127.0.0.1", ports.api_local)
        try:
            good = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav.MAVLink(None, 245, 190))
            bad_crc = bytearray(good)
            bad_crc[-1] ^= 0xFF
            unknown = bytearray(good)
            unknown[7:10] = (0x7F_FF_F0).to_bytes(3, "little")  # a message id nobody defines
            for blob in (b"\x00garbage\xfd\x09", bytes(bad_crc), bytes(unknown), b"\xfd" * 300):
                raw.sendto(blob, target)
        finally:
            raw.close()
        rejected_before = ap.counters["setpoint_rejected"]
        for values in ((NAN, 0, 0), (1e6, 0, 0), (0, math.inf, 0)):
            for _ in range(10):
                send_velocity(gcs, 1, *values)
        send_velocity(
            gcs, 1, 0, 0, 0, frame=mav.MAV_FRAME_LOCAL_OFFSET_NED
        )  # PX4 refuses this frame
        assert command(gcs, 1, 176, NAN, NAN, NAN) == mav.MAV_RESULT_DENIED
        assert wait_for(lambda: ap.counters["setpoint_rejected"] >= rejected_before + 31, 3.0), (
            ap.counters
        )
        assert wait_for(lambda: ap.counters["bad_data"] >= 2, 3.0), ap.counters
        assert ap.counters["unknown_message"] >= 1, ap.counters
        assert ap.armed and ap.state.on_ground  # alive, armed, and has not moved
        assert abs(ap.state.pos).max() < 1e-9


def test_global_int_position_target_and_command_int(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="px4")
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        assert wait_for(lambda: ap.ready, 5.0)
        home = recv(gcs, "GLOBAL_POSITION_INT", 3.0)
        # 20 m north, 10 m east of home, 8 m up (relative altitude frame), position only.
        lat = home.lat + round(20.0 / 111_200 * 1e7)
        lon = home.lon + round(10.0 / (111_200 * math.cos(math.radians(home.lat / 1e7))) * 1e7)

        def target() -> None:
            gcs.mav.set_position_target_global_int_send(
                0, 1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0x0DF8, lat, lon, 8.0,
                0, 0, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip

        target()
        # DO_SET_MODE as COMMAND_INT this time (x, y integer fields unused).
        gcs.mav.command_int_send(1, 1, 0, mav.MAV_CMD_DO_SET_MODE, 0, 0, 1, 6, 0, 0, 0, 0, 0)
        ack = recv(gcs, "COMMAND_ACK", 3.0, lambda m: m.command == mav.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
        assert command(gcs, 1, 400, 1) == mav.MAV_RESULT_ACCEPTED
        expected = geodetic_to_ned(lat / 1e7, lon / 1e7, ap.home.alt_m + 8.0, ap.home)
        deadline = ft.call(ft.fleet.sim_time) + 25.0
        while ft.call(ft.fleet.sim_time) < deadline and abs(ap.state.pos - expected).max() > 0.1:
            target()
            recv(gcs, "LOCAL_POSITION_NED", 0.1)
        assert ap.state.pos == pytest.approx(expected, abs=0.1)
        assert expected[0] == pytest.approx(20.0, abs=0.3) and expected[1] == pytest.approx(
            10.0, abs=0.3
        )
