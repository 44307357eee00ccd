"""sim_bridge's ground-station protocols without sockets: FTP NAKs, missions, PROTOCOL_VERSION."""

from __future__ import annotations

import struct

import pytest
from pymavlink.generator.mavcrc import x25crc

from sim_bridge import ftp, param_file
from sim_bridge.mavlink import PROTOCOL_VERSION_CRC_EXTRA, ProtocolVersion, mav
from sim_bridge.missions import RETRIES, RETRY_S, Missions
from sim_bridge.personas.ardupilot import ArduPilot

ENC = mav.MAVLink(None, srcSystem=1, srcComponent=1)


def _from_gcs(msg):
    """``msg`` as if decoded from the GCS 245/190."""
    decoded = mav.MAVLink(None).decode(bytearray(msg.pack(mav.MAVLink(None, 245, 190))))
    return decoded


def _crc_extra(name: str, fields: list[tuple[str, str, int]]) -> int:
    crc = x25crc(f"{name} ")
    for ftype, fname, length in fields:
        crc.accumulate(f"{ftype} {fname} ")
        if length:
            crc.accumulate([length])
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


def test_protocol_version_crc_extra_follows_from_its_definition() -> None:
    # The same computation gives pymavlink's own value for TIMESYNC.
    assert _crc_extra("TIMESYNC", [("int64_t", "tc1", 0), ("int64_t", "ts1", 0)]) == 34
    fields = [("uint16_t", "version", 0), ("uint16_t", "min_version", 0),
              ("uint16_t", "max_version", 0), ("uint8_t", "spec_version_hash", 8),
              ("uint8_t", "library_version_hash", 8)]  # fmt: skip
    assert _crc_extra("PROTOCOL_VERSION", fields) == PROTOCOL_VERSION_CRC_EXTRA
    buf = ProtocolVersion(200, 100, 200, b"\1" * 8, b"\2" * 8).pack(ENC)
    assert buf[7:10] == (300).to_bytes(3, "little") and buf[1] == 22


def test_ftp_answers_every_request_with_a_nak_or_ack() -> None:
    def ask(opcode: int, seq: int = 5) -> tuple[int, int, int, int, bytes]:
        req = struct.pack("<HBBBBBBI", seq, 0, opcode, 0, 0, 0, 0, 0)
        (reply,) = ftp.FtpServer().replies(req)  # a server without files
        assert len(reply) == ftp.PAYLOAD_LEN
        return ftp.decode(reply)

    assert ask(ftp.OPEN_FILE_RO) == (6, ftp.NAK, ftp.OPEN_FILE_RO, 1, bytes([ftp.FILE_NOT_FOUND]))
    assert ask(ftp.LIST_DIRECTORY)[4] == bytes([ftp.FILE_NOT_FOUND])
    assert ask(ftp.READ_FILE)[4] == bytes([ftp.INVALID_SESSION])
    assert ask(200)[4] == bytes([ftp.UNKNOWN_COMMAND])
    assert ask(ftp.RESET_SESSIONS, 0xFFFF)[:4] == (0, ftp.ACK, ftp.RESET_SESSIONS, 0)
    assert ftp.FtpServer().replies(b"\x01\x02") == []  # too short: ignored
    assert ftp.FtpServer().replies(struct.pack("<HBBBBBBI", 1, 0, ftp.NAK, 0, 0, 0, 0, 0)) == []


def test_mission_upload_in_order_with_retries_and_limits() -> None:
    m = Missions()
    out = m.handle(_from_gcs(mav.MAVLink_mission_count_message(1, 1, 2, 0)), "api", ENC, 0.0)
    assert [(r.get_type(), r.seq) for r in out] == [("MISSION_REQUEST_INT", 0)]

    def item(seq: int, legacy: bool = False):
        cls = mav.MAVLink_mission_item_message if legacy else mav.MAVLink_mission_item_int_message
        lat = 47.5 if legacy else 475_000_000
        return _from_gcs(cls(1, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 0, 0, 0, 0,
                             lat, 8.5 if legacy else 85_000_000, 10.0, 0))  # fmt: skip

    # Out of sequence: the expected item is asked for again.
    assert [r.seq for r in m.handle(item(1), "api", ENC, 0.1)] == [0]
    assert [r.seq for r in m.handle(item(0), "api", ENC, 0.2)] == [1]
    # An unanswered request is repeated, then the upload is cancelled.
    resent = m.resend_due(ENC, 0.2 + RETRY_S)
    assert [(link, r.seq) for link, r in resent] == [("api", 1)]
    ack = m.handle(item(1, legacy=True), "api", ENC, 1.5)
    assert ack[0].get_type() == "MISSION_ACK" and ack[0].type == mav.MAV_MISSION_ACCEPTED
    assert [(it.x, it.y) for it in m.plans[0]] == [(475_000_000, 85_000_000)] * 2
    m.handle(_from_gcs(mav.MAVLink_mission_count_message(1, 1, 1, 2)), "gcs", ENC, 2.0)
    for k in range(RETRIES):
        assert len(m.resend_due(ENC, 2.0 + (k + 1) * RETRY_S)) == 1
    (link, cancel), = m.resend_due(ENC, 2.0 + (RETRIES + 1) * RETRY_S)  # fmt: skip
    assert link == "gcs" and cancel.type == mav.MAV_MISSION_OPERATION_CANCELLED
    assert m.uploads == {} and m.plans[2] == []
    big = m.handle(_from_gcs(mav.MAVLink_mission_count_message(1, 1, 10**4, 0)), "api", ENC, 9)
    assert big[0].type == mav.MAV_MISSION_NO_SPACE and len(m.plans[0]) == 2
    odd = m.handle(_from_gcs(mav.MAVLink_mission_request_list_message(1, 1, 7)), "api", ENC, 9)
    assert odd[0].type == mav.MAV_MISSION_UNSUPPORTED


def test_mission_download_legacy_and_clear_all() -> None:
    m = Missions()
    m.handle(_from_gcs(mav.MAVLink_mission_count_message(1, 1, 1, 1)), "api", ENC, 0.0)
    m.handle(_from_gcs(mav.MAVLink_mission_item_int_message(
        1, 1, 0, mav.MAV_FRAME_GLOBAL_INT, 5003, 0, 1, 30.0, 0, 0, 0, 475_000_000, 85_000_000,
        0.0, 1)), "api", ENC, 0.1)  # fmt: skip
    (legacy,) = m.handle(_from_gcs(mav.MAVLink_mission_request_message(1, 1, 0, 1)), "a", ENC, 1)
    assert legacy.get_type() == "MISSION_ITEM" and abs(legacy.x - 47.5) < 1e-6
    (bad,) = m.handle(_from_gcs(mav.MAVLink_mission_request_int_message(1, 1, 3, 1)), "a", ENC, 1)
    assert bad.type == mav.MAV_MISSION_INVALID_SEQUENCE
    clear = mav.MAVLink_mission_clear_all_message(1, 1, mav.MAV_MISSION_TYPE_ALL)
    (ack,) = m.handle(_from_gcs(clear), "a", ENC, 2)
    assert ack.type == mav.MAV_MISSION_ACCEPTED and all(p == [] for p in m.plans.values())


def _ftp(seq: int, opcode: int, data: bytes = b"", size: int | None = None, at: int = 0) -> bytes:
    n = len(data) if size is None else size
    return struct.pack("<HBBBBBBI", seq, 0, opcode, n, 0, 0, 0, at) + data


def test_ftp_serves_ardupilots_parameter_file_as_mavproxy_reads_it() -> None:
    param_ftp = pytest.importorskip("MAVProxy.modules.lib.param_ftp")  # a test dependency

    persona = ArduPilot()
    specs = persona.all_params()
    values = persona.initial_params(3)
    values["RTL_ALT"] = 2500  # changed: its default travels beside it
    kinds = {k: s.kind for k, s in specs.items()}
    data = param_file.encode(values, kinds, {k: s.default for k, s in specs.items()})
    server = ftp.FtpServer(lambda path: data if path.startswith("@PARAM/param.pck") else None)
    name = b"@PARAM/param.pck?withdefaults=1"
    (opened,) = server.replies(_ftp(1, ftp.OPEN_FILE_RO, name))
    assert ftp.decode(opened) == (2, ftp.ACK, ftp.OPEN_FILE_RO, 4, struct.pack("<I", len(data)))
    got = b""
    while True:  # burst after burst, as MAVProxy asks, until the end of the file
        asked = _ftp(2, ftp.BURST_READ_FILE, size=239, at=len(got))
        burst = [ftp.decode(r) for r in server.replies(asked)]
        if burst[0][1] == ftp.NAK:
            assert burst[0][4] == bytes([ftp.END_OF_FILE])
            break
        got += b"".join(b[4] for b in burst)
    assert got == data
    decoded = param_ftp.ftp_param_decode(got)
    assert decoded is not None and decoded.defaults is not None
    params = {n.decode(): v for n, v, _ in decoded.params}
    assert set(params) == set(values) and params["SYSID_THISMAV"] == 3
    assert all(abs(params[k] - v) < 1e-5 * max(1.0, abs(v)) for k, v in values.items())
    defaults = {n.decode(): v for n, v, _ in decoded.defaults}
    assert (params["RTL_ALT"], defaults["RTL_ALT"]) == (2500, specs["RTL_ALT"].default)
    (read,) = server.replies(_ftp(3, ftp.READ_FILE, size=10, at=6))
    assert ftp.decode(read)[1:] == (ftp.ACK, ftp.READ_FILE, 10, data[6:16])
    assert ftp.decode(server.replies(_ftp(4, ftp.TERMINATE_SESSION))[0])[1] == ftp.ACK
    (closed,) = server.replies(_ftp(5, ftp.READ_FILE, size=10))
    assert ftp.decode(closed)[4] == bytes([ftp.INVALID_SESSION])
    (other,) = server.replies(_ftp(6, ftp.OPEN_FILE_RO, b"@SYS/threads.txt"))
    assert ftp.decode(other)[4] == bytes([ftp.FILE_NOT_FOUND])


def test_parameter_file_names_share_prefixes_and_types_fit() -> None:
    param_ftp = pytest.importorskip("MAVProxy.modules.lib.param_ftp")  # a test dependency

    values = {"RTL_ALT_FINAL": 0.0, "RTL_ALT": 1500.0, "RTL": 7.0, "A" * 20: 1.5, "B": -3.0}
    kinds = {"RTL_ALT": mav.MAV_PARAM_TYPE_INT32, "RTL": mav.MAV_PARAM_TYPE_UINT8,
             "B": mav.MAV_PARAM_TYPE_INT8}  # fmt: skip
    data = param_file.encode(values, kinds)
    assert struct.unpack_from("<HHH", data) == (param_file.MAGIC, 5, 5)
    decoded = param_ftp.ftp_param_decode(data)
    assert decoded is not None and decoded.defaults is None
    assert [(n.decode(), v, t) for n, v, t in decoded.params] == [
        ("RTL_ALT_FINAL", 0.0, 4), ("RTL_ALT", 1500, 3), ("RTL", 7, 2), ("A" * 16, 1.5, 4),
        ("B", -3, 1),
    ]  # fmt: skip


@pytest.mark.parametrize("value, expected", [(1e30, 127), (-1e30, -128), (300.4, 127), (3.6, 4)])
def test_an_ardupilot_integer_parameter_set_beyond_its_type_is_held_within_it(
    value: float, expected: int
) -> None:
    """One PARAM_SET of 1e30 to an AP_Int8 used to be stored as it came: the parameter file
    could then not be packed, and every later FTP fetch of it (MAVProxy's, at connection)
    failed inside the simulator's datagram handler."""
    from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
    from sim_bridge.telemetry import Streams
    from swarm_common.geodesy import GeoPoint

    ap = Autopilot(1, ArduPilot(), GeoPoint(47.4, 8.5, 488.0), SimAutopilotSettings(), 0.0)
    sent: list = []
    ap.add_link("gcs", Streams({}, 50.0), sent.append)
    kind = ap.mavlink.param_specs["FRAME_CLASS"].kind
    assert kind == mav.MAV_PARAM_TYPE_INT8
    ap.handle(_from_gcs(ENC.param_set_encode(1, 1, b"FRAME_CLASS", value, kind)), "gcs", 1.0)
    assert ap.params["FRAME_CLASS"] == expected
    (echo,) = [m for m in sent if m.get_type() == "PARAM_VALUE"]
    assert echo.param_value == expected
    data = ap.mavlink._file("@PARAM/param.pck")
    assert data is not None
    param_ftp = pytest.importorskip("MAVProxy.modules.lib.param_ftp")
    params = {n.decode(): v for n, v, _ in param_ftp.ftp_param_decode(data).params}
    assert params["FRAME_CLASS"] == expected


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_a_ping_is_answered_as_each_autopilot_does(persona: str) -> None:
    """PX4 (``MavlinkReceiver::handle_message_ping``) sends a request (target 0/0) back on
    its link with the same seq and time_usec, addressed to the sender, and answers nothing
    else; ArduPilot (``GCS_MAVLINK::handle_message``: no PING case) answers none."""
    from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
    from sim_bridge.personas import PERSONAS
    from sim_bridge.telemetry import Streams
    from swarm_common.geodesy import GeoPoint

    ap = Autopilot(1, PERSONAS[persona](), GeoPoint(47.4, 8.5, 488.0), SimAutopilotSettings(), 0.0)
    sent: dict[str, list] = {"gcs": [], "api": []}
    for name, out in sent.items():
        ap.add_link(name, Streams({}, 50.0), out.append)
    ap.handle(_from_gcs(ENC.ping_encode(123456789, 42, 0, 0)), "gcs", 1.0)
    ap.handle(_from_gcs(ENC.ping_encode(5, 43, 1, 1)), "gcs", 1.0)  # an answer to us
    ap.handle(_from_gcs(ENC.ping_encode(5, 44, 7, 0)), "gcs", 1.0)  # for another system
    pings = [m for m in sent["gcs"] + sent["api"] if m.get_type() == "PING"]
    if persona == "ardupilot":
        assert pings == []
        return
    (reply,) = pings
    assert reply in sent["gcs"]  # on the link it came from
    assert (reply.time_usec, reply.seq, reply.target_system, reply.target_component) == (
        123456789, 42, 245, 190,
    )  # fmt: skip


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_get_message_interval_is_answered_as_each_autopilot_does(persona: str) -> None:
    """MAV_CMD_GET_MESSAGE_INTERVAL (510) was UNSUPPORTED; both answer MESSAGE_INTERVAL on
    the link, then the ACK: PX4 (MavlinkReceiver::get_message_interval) the stream's µs or 0,
    ACCEPTED; ArduPilot (handle_command_get_message_interval) its ms in µs, -1 when not
    streamed, and 0 with FAILED for a message it does not know."""
    from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
    from sim_bridge.personas import PERSONAS
    from sim_bridge.telemetry import Streams
    from swarm_common.geodesy import GeoPoint

    ap = Autopilot(1, PERSONAS[persona](), GeoPoint(47.4, 8.5, 488.0), SimAutopilotSettings(), 0.0)
    sent: list = []
    # GLOBAL_POSITION_INT at 4 Hz; ATTITUDE every 3 000 s (3e9 µs: beyond interval_us's int32)
    ap.add_link("gcs", Streams({33: 4.0, 30: 1 / 3000}, 50.0), sent.append)

    def ask(msg_id: float) -> tuple[int, int, int]:
        sent.clear()
        ap.handle(_from_gcs(ENC.command_long_encode(1, 1, 510, 0, msg_id, 0, 0, 0, 0, 0, 0)),
                  "gcs", 1.0)  # fmt: skip
        (interval,) = [m for m in sent if m.get_type() == "MESSAGE_INTERVAL"]
        (ack,) = [m for m in sent if m.get_type() == "COMMAND_ACK"]
        assert sent.index(interval) < sent.index(ack) and ack.command == 510
        return interval.message_id, interval.interval_us, ack.result

    ok, failed = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_FAILED
    assert ask(30) == (30, 2**31 - 1, ok)  # held within the field, never a struct.error
    if persona == "px4":
        assert ask(33) == (33, 250000, ok)
        assert ask(32) == (32, 0, ok)  # LOCAL_POSITION_NED: not streamed here
        assert ask(9999) == (9999, 0, ok)
    else:
        assert ask(33) == (33, 250000, ok)
        assert ask(32) == (32, -1, ok)
        assert ask(9999) == (9999, 0, failed)
    sent.clear()
    ap.handle(_from_gcs(ENC.command_long_encode(1, 1, 510, 0, float("nan"), 0, 0, 0, 0, 0, 0)),
              "gcs", 1.0)  # fmt: skip
    assert [m.result for m in sent if m.get_type() == "COMMAND_ACK"] == [mav.MAV_RESULT_DENIED]
