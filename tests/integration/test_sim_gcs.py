"""The simulator as a ground station (QGC, MAVProxy) meets it: the connection sequence.

A pymavlink client on the API link walks QGC's InitialConnectStateMachine steps
(AUTOPILOT_VERSION, PROTOCOL_VERSION, parameters, mission, fence, rally), MAVProxy's FTP
parameter attempt, and checks the answers a real PX4 or ArduCopter gives.
"""

from __future__ import annotations

import itertools
import struct
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav
from pymavlink.generator.mavcrc import x25crc

from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import (
    client,
    command,
    drain,
    fleet_config,
    recv,
    running,
    wait_for,
)

pytestmark = pytest.mark.integration

FTP_HEADER = struct.Struct("<HBBBBBBI")


def _crc_extra_of_protocol_version() -> int:
    """CRC_EXTRA computed from common.xml's field list, as mavgen does."""
    crc = x25crc(b"PROTOCOL_VERSION ")
    for ftype, name, length in (
        ("uint16_t", "version", 0), ("uint16_t", "min_version", 0),
        ("uint16_t", "max_version", 0), ("uint8_t", "spec_version_hash", 8),
        ("uint8_t", "library_version_hash", 8),
    ):  # fmt: skip
        crc.accumulate_str(f"{ftype} {name} ")
        if length:
            crc.accumulate([length])
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


def _ftp(gcs: Any, opcode: int, seq: int, data: bytes = b"") -> tuple[int, int, int, bytes]:
    """Send one FTP request; the reply's (seq, opcode, req_opcode, data), within 0.5 s."""
    payload = FTP_HEADER.pack(seq, 0, opcode, len(data), 0, 0, 0, 0) + data
    drain(gcs)
    gcs.mav.file_transfer_protocol_send(0, 1, 1, list(payload.ljust(251, b"\0")))
    reply = recv(gcs, "FILE_TRANSFER_PROTOCOL", 0.5)
    assert reply is not None, "no FTP answer"
    raw = bytes(reply.payload)
    rseq, _s, op, size, req, _b, _p, _o = FTP_HEADER.unpack_from(raw)
    return rseq, op, req, raw[12 : 12 + size]


def _params(gcs: Any) -> dict[str, Any]:
    drain(gcs)
    gcs.mav.param_request_list_send(1, 1)
    got: dict[str, Any] = {}
    total = None
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and (total is None or len(got) < total):
        m = recv(gcs, "PARAM_VALUE", 1.0)
        if m is not None:
            got[m.param_id] = m
            total = m.param_count
    assert total is not None and len(got) == total
    assert sorted(m.param_index for m in got.values()) == list(range(total))
    return got


def _upload(gcs: Any, items: list[tuple[int, int, int, float]], mtype: int) -> int:
    """Upload (command, lat e7, lon e7, alt) items; the MISSION_ACK type."""
    drain(gcs)
    gcs.mav.mission_count_send(1, 1, len(items), mtype)
    for _ in items:
        req = recv(gcs, "MISSION_REQUEST_INT", 1.0, lambda m: m.mission_type == mtype)
        assert req is not None
        cmd, lat, lon, alt = items[req.seq]
        gcs.mav.mission_item_int_send(
            1, 1, req.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, 0, 0, 0, 0,
            lat, lon, alt, mtype,
        )  # fmt: skip
    ack = recv(gcs, "MISSION_ACK", 1.0, lambda m: m.mission_type == mtype)
    assert ack is not None
    return int(ack.type)


def _download(gcs: Any, mtype: int) -> list[tuple[int, int, int, float]]:
    drain(gcs)
    gcs.mav.mission_request_list_send(1, 1, mtype)
    count = recv(gcs, "MISSION_COUNT", 1.0, lambda m: m.mission_type == mtype)
    assert count is not None
    out = []
    for seq in range(count.count):
        gcs.mav.mission_request_int_send(1, 1, seq, mtype)
        it = recv(gcs, "MISSION_ITEM_INT", 1.0, lambda m, s=seq: m.seq == s)
        assert it is not None and it.mission_type == mtype
        out.append((it.command, it.x, it.y, it.z))
    gcs.mav.mission_ack_send(1, 1, mav.MAV_MISSION_ACCEPTED, mtype)
    return out


def _refused_with_text(gcs: Any, cmd: int, *params: float) -> tuple[int, str]:
    """Send COMMAND_LONG; its ACK result and the STATUSTEXT sent with it (either order)."""
    p = list(params) + [0.0] * (7 - len(params))
    drain(gcs)
    gcs.mav.command_long_send(1, 1, cmd, 0, *p)
    result, text = None, None
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and (result is None or text is None):
        m = recv(gcs, ["COMMAND_ACK", "STATUSTEXT"], 0.5)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            text = m.text
        elif m.command == cmd:
            result = int(m.result)
    assert result is not None and text is not None, (result, text)
    return result, text


def _seq_gaps(gcs: Any, seconds: float) -> tuple[int, int]:
    """(messages heard from system 1, messages missing by their sequence numbers)."""
    seqs = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = gcs.recv_match(blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1 and m.get_type() != "BAD_DATA":
            seqs.append(m.get_seq())
    missing = sum((b - a - 1) % 256 for a, b in itertools.pairwise(seqs))
    return len(seqs), missing


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_qgc_connection_sequence(persona: str, ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona=persona)
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        assert wait_for(lambda: ap.ready, 5.0)
        rx = ap.counters["rx"]
        gcs.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 10, 1)
        if persona == "ardupilot":  # its own message: handled, not ignored
            assert wait_for(lambda: ap.counters["rx"] > rx, 2.0)
            assert ap.counters["ignored_not_this_autopilot"] == 0
        else:  # PX4 has no REQUEST_DATA_STREAM: ignored, and counted
            assert wait_for(lambda: ap.counters["ignored_not_this_autopilot"] >= 1, 2.0)

        # Sequence numbers count up by one on a clean link, whatever the message, on each
        # link by itself (the GCS link's are its own, not the API link's).
        heard, missing = _seq_gaps(gcs, 1.5)
        assert heard > 20 and missing == 0
        with client(ports.gcs_remote) as gcs_link:
            assert recv(gcs_link, "HEARTBEAT", 3.0) is not None
            if persona == "ardupilot":  # ArduCopter streams on a link only when asked
                gcs_link.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 10, 1)
            heard, missing = _seq_gaps(gcs_link, 1.0)
            assert heard > 10 and missing == 0

        # AUTOPILOT_VERSION: a current release of each, MISSION_INT advertised.
        assert command(gcs, 1, mav.MAV_CMD_REQUEST_MESSAGE, 148) == mav.MAV_RESULT_ACCEPTED
        ver = recv(gcs, "AUTOPILOT_VERSION", 1.0)
        assert ver is not None
        major, minor, _patch, kind = ver.flight_sw_version.to_bytes(4, "big")
        assert (major, minor) == ((1, 15) if persona == "px4" else (4, 5)) and kind == 255
        assert ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2

        # PROTOCOL_VERSION (pymavlink's dialect lacks it: checked from the raw frame).
        for cmd, p1 in ((mav.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1), (512, 300)):
            assert command(gcs, 1, cmd, p1) == mav.MAV_RESULT_ACCEPTED
            pv = recv(gcs, "UNKNOWN_300", 1.0)
            assert pv is not None
            buf = bytes(pv.get_msgbuf())
            crc = x25crc(buf[1:-2])
            crc.accumulate([_crc_extra_of_protocol_version()])
            assert struct.unpack("<H", buf[-2:])[0] == crc.crc
            payload = buf[10 : 10 + buf[1]].ljust(22, b"\0")  # MAVLink 2 trims trailing zeros
            version, low, high = struct.unpack("<HHH", payload[:6])
            assert (version, low, high) == (200, 100, 200)

        # Parameters: the autopilot's own names, each with its own type, among them those
        # QGC, MAVProxy and MAVSDK read on connecting.
        params = _params(gcs)
        assert len(params) >= 35, sorted(params)
        int8, int16 = mav.MAV_PARAM_TYPE_INT8, mav.MAV_PARAM_TYPE_INT16
        int32, real32 = mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_REAL32
        read_at_connection = (
            {"COM_RC_IN_MODE": int32, "CAL_ACC0_ID": int32, "CAL_GYRO0_ID": int32,
             "CAL_MAG0_ID": int32, "BAT1_N_CELLS": int32, "BAT1_V_CHARGED": real32}
            if persona == "px4"
            else {"ARMING_CHECK": int32, "BATT_CAPACITY": int32, "SYSID_MYGCS": int16,
                  "FLTMODE1": int8, "FRAME_TYPE": int8, "COMPASS_DEV_ID": int32,
                  "INS_ACC_ID": int32, "BATT_LOW_VOLT": real32}
        )  # fmt: skip
        for name, ptype in read_at_connection.items():
            assert name in params and params[name].param_type == ptype, name
        if persona == "px4":
            assert "SYSID_THISMAV" not in params and "MAV_SYS_ID" in params
            auto = params["SYS_AUTOSTART"]
            assert auto.param_type == mav.MAV_PARAM_TYPE_INT32
            assert struct.unpack("<i", struct.pack("<f", auto.param_value))[0] == 4001  # bytewise
            assert params["MIS_TAKEOFF_ALT"].param_type == mav.MAV_PARAM_TYPE_REAL32
        else:
            assert "MAV_SYS_ID" not in params and params["SYSID_THISMAV"].param_value == 1.0
            assert params["SYSID_THISMAV"].param_type == mav.MAV_PARAM_TYPE_INT16
            assert params["FRAME_CLASS"].param_type == mav.MAV_PARAM_TYPE_INT8
            assert params["FORMAT_VERSION"].param_value == 120.0  # C cast
            assert params["GUID_TIMEOUT"].param_type == mav.MAV_PARAM_TYPE_REAL32

        # MAVProxy's (and QGC's) FTP parameter download: the packed file, opened and read.
        seq, op, req, data = _ftp(gcs, 4, 7, b"@PARAM/param.pck?withdefaults=1\0")
        assert (seq, op, req, len(data)) == (8, 128, 4, 4)  # ACK with the file's size
        size = struct.unpack("<I", data)[0]
        seq, op, req, data = _ftp(gcs, 5, 8)  # ReadFile at 0 (size 0: a whole block)
        assert (op, req, len(data)) == (128, 5, min(size, 239))
        magic, count, total = struct.unpack_from("<HHH", data)
        assert magic == 0x671C and count == total == len(params)  # with defaults
        assert _ftp(gcs, 1, 9)[1] == 128  # TerminateSession: ACK
        seq, op, req, data = _ftp(gcs, 4, 10, b"@SYS/threads.txt\0")
        assert (seq, op, req, data) == (11, 129, 4, bytes([10]))  # NAK FileNotFound
        seq, op, req, data = _ftp(gcs, 99, 8)
        assert (op, req, data) == (129, 99, bytes([7]))  # NAK UnknownCommand
        assert _ftp(gcs, 2, 9)[1] == 128  # ResetSessions: ACK

        # Mission, fence and rally: upload, list, download, clear; each its own plan.
        lat, lon = round(ap.home.lat_deg * 1e7), round(ap.home.lon_deg * 1e7)
        plans = {
            mav.MAV_MISSION_TYPE_MISSION: [
                (mav.MAV_CMD_NAV_TAKEOFF, lat, lon, 10.0),
                (mav.MAV_CMD_NAV_WAYPOINT, lat + 1000, lon, 15.0),
                (mav.MAV_CMD_NAV_LAND, lat + 1000, lon + 1000, 0.0),
            ],
            mav.MAV_MISSION_TYPE_FENCE: [
                (mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, lat, lon, 0.0),
            ],
            mav.MAV_MISSION_TYPE_RALLY: [(mav.MAV_CMD_NAV_RALLY_POINT, lat - 500, lon, 20.0)],
        }
        for mtype, items in plans.items():
            assert _download(gcs, mtype) == []  # empty at boot
            assert _upload(gcs, items, mtype) == mav.MAV_MISSION_ACCEPTED
        for mtype, items in plans.items():
            assert _download(gcs, mtype) == items
        gcs.mav.mission_clear_all_send(1, 1, mav.MAV_MISSION_TYPE_MISSION)
        ack = recv(gcs, "MISSION_ACK", 1.0)
        assert ack is not None and ack.type == mav.MAV_MISSION_ACCEPTED
        assert _download(gcs, mav.MAV_MISSION_TYPE_MISSION) == []
        assert _download(gcs, mav.MAV_MISSION_TYPE_FENCE) == plans[mav.MAV_MISSION_TYPE_FENCE]
        for mtype in (mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY):  # each by itself
            others = [
                t for t in (mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY) if t > mtype
            ]
            drain(gcs)
            gcs.mav.mission_clear_all_send(1, 1, mtype)
            ack = recv(gcs, "MISSION_ACK", 1.0, lambda m, t=mtype: m.mission_type == t)
            assert ack is not None and ack.type == mav.MAV_MISSION_ACCEPTED
            assert _download(gcs, mtype) == []
            for other in others:
                assert _download(gcs, other) == plans[other]

        # Telemetry a ground station shows: VFR_HUD, GPS accuracy, attitude rates.
        hud = recv(gcs, "VFR_HUD", 2.0)
        assert hud is not None and hud.alt == pytest.approx(ap.home.alt_m, abs=1.0)
        gps = recv(gcs, "GPS_RAW_INT", 2.0)
        assert gps is not None and gps.fix_type == 3
        assert gps.eph > 0 and gps.epv > 0 and gps.h_acc > 0 and gps.v_acc > 0
        att = [recv(gcs, "ATTITUDE", 1.0) for _ in range(5)]
        assert any(a.rollspeed != 0.0 or a.pitchspeed != 0.0 for a in att)

        # A refused arm says why, as this autopilot words it.
        ft.call(lambda: ft.fleet.inject(0, "gps_loss", True))
        refused = 1 if persona == "px4" else 4
        result, text = _refused_with_text(gcs, 400, 1)
        prefix = "Preflight Fail: " if persona == "px4" else "PreArm: "
        assert result == refused and text.startswith(prefix), text
        # And a refused mode change.
        mode = (1, 6, 0) if persona == "px4" else (1, 4, 0)
        result, text = _refused_with_text(gcs, 176, *mode)
        expected = (
            "Switching to Offboard is currently not available"
            if persona == "px4"
            else "Mode change to GUIDED failed: requires position"
        )
        assert result == refused and text == expected
        ft.call(lambda: ft.fleet.inject(0, "gps_loss", False))


def test_ardupilot_set_mode_4_is_guided_not_takeoff(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="ardupilot")
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        ap = ft.fleet.vehicles[0].autopilot
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        assert wait_for(lambda: ap.ready, 5.0)
        gcs.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        assert wait_for(lambda: ap.mode.value == "offboard", 2.0), ap.mode
        hb = recv(gcs, "HEARTBEAT", 2.0, lambda m: m.custom_mode == 4)
        assert hb is not None
        assert command(gcs, 1, 176, 1, 5, 0) == mav.MAV_RESULT_ACCEPTED  # LOITER
        assert command(gcs, 1, 176, 1, 4, 0) == mav.MAV_RESULT_ACCEPTED
        assert ap.mode.value == "offboard"


def test_lost_messages_show_as_sequence_gaps(ports: PortBlock) -> None:
    cfg = fleet_config(ports, vehicles=1, persona="px4")
    with running(cfg) as ft, client(ports.api_remote) as gcs:
        assert recv(gcs, "HEARTBEAT", 5.0) is not None
        ft.call(lambda: ft.fleet.inject(0, "link_loss", True, 0.3))
        heard, missing = _seq_gaps(gcs, 2.0)
        dropped = ft.call(lambda: ft.fleet.vehicles[0].autopilot.counters["link_out_dropped"])
        assert heard > 50 and dropped > 10
        assert 0.15 < missing / (heard + missing) < 0.45  # about the 30 % dropped
