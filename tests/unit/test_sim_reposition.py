"""MAV_CMD_DO_REPOSITION (192), REQUEST_MESSAGE of MESSAGE_INTERVAL and LOG_REQUEST_LIST in
the simulator, without sockets; each was answered UNSUPPORTED or not at all before.

PX4 (Navigator, Commander): applied when armed and switching to Hold (CHANGE_MODE, bit 1 of
param 2) or already in it; an unset (NaN) latitude, longitude or altitude keeps the current
one. ArduPilot (GCS_MAVLINK_Copter::handle_command_int_do_reposition): DENIED outside GUIDED
without the flag, and for a point that needs sanitizing (0/0, unset); else flown in GUIDED.
"""

from __future__ import annotations

import math

import pytest

from sim_bridge import telemetry
from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.mavlink import Message, mav
from sim_bridge.modes import FlightMode
from sim_bridge.personas import PERSONAS
from swarm_common.geodesy import GeoPoint, ned_to_geodetic

HOME = GeoPoint(47.397742, 8.545594, 488.0)
DT = 0.02
GCS = mav.MAVLink(None, srcSystem=245, srcComponent=190)
NAN = math.nan


def _from_gcs(msg: Message) -> Message:
    return mav.MAVLink(None).decode(bytearray(msg.pack(GCS)))


def _flying(persona: str) -> tuple[Autopilot, list[Message]]:
    """Armed and holding at 5 m above home."""
    ap = Autopilot(1, PERSONAS[persona](), HOME, SimAutopilotSettings(ready_after=1.0), 0.0)
    sent: list[Message] = []
    ap.add_link("gcs", telemetry.Streams({}, 50.0), sent.append)
    f = ap.flight
    t = _run(ap, 0.0, 1.5)
    if persona == "ardupilot":
        assert f.set_mode(FlightMode.OFFBOARD, "test") == mav.MAV_RESULT_ACCEPTED
        assert f.request_arm(True, False) == mav.MAV_RESULT_ACCEPTED
        assert f.takeoff(5.0) == mav.MAV_RESULT_ACCEPTED
    else:
        assert f.request_arm(True, False) == mav.MAV_RESULT_ACCEPTED
        assert f.takeoff(HOME.alt_m + 5.0) == mav.MAV_RESULT_ACCEPTED
    t = _run(ap, t, 8.0)
    assert ap.state.pos[2] == pytest.approx(-5.0, abs=0.3) and not ap.state.on_ground
    ap.now = t
    sent.clear()
    return ap, sent


def _run(ap: Autopilot, t0: float, seconds: float) -> float:
    t = t0
    for _ in range(round(seconds / DT)):
        t += DT
        ap.tick(t, DT)
    ap.now = t
    return t


def _command(ap: Autopilot, sent: list[Message], msg: Message) -> int:
    sent.clear()
    ap.handle(_from_gcs(msg), "gcs", ap.now)
    (ack,) = [m for m in sent if m.get_type() == "COMMAND_ACK"]
    assert ack.command == 192
    return int(ack.result)


def _goto_int(lat: float, lon: float, alt: float, flags: float, frame: int = 0) -> Message:
    return GCS.command_int_encode(
        1, 1, frame, 192, 0, 0, -1, flags, 0, NAN, round(lat * 1e7), round(lon * 1e7), alt
    )


TARGET = ned_to_geodetic(30.0, -20.0, -12.0, HOME)  # 30 m north, 20 m west, 12 m up


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_reposition_flies_to_the_point(persona: str) -> None:
    ap, sent = _flying(persona)
    lat, lon, alt = TARGET.lat_deg, TARGET.lon_deg, TARGET.alt_m
    assert _command(ap, sent, _goto_int(lat, lon, alt, 1)) == mav.MAV_RESULT_ACCEPTED
    assert ap.mode == PERSONAS[persona]().reposition_mode
    _run(ap, ap.now, 25.0)
    assert ap.state.pos == pytest.approx([30.0, -20.0, -12.0], abs=0.5)
    assert ap.counters["reposition"] == 1


def test_px4_reposition_without_the_flag_applies_only_in_hold() -> None:
    ap, sent = _flying("px4")
    ap.flight.set_mode(FlightMode.POSITION, "test")
    here = ap.state.pos.copy()
    lat, lon, alt = TARGET.lat_deg, TARGET.lon_deg, TARGET.alt_m
    msg = GCS.command_long_encode(1, 1, 192, 0, -1, 0, 0, NAN, lat, lon, alt)  # p2 0: no flag
    assert _command(ap, sent, msg) == mav.MAV_RESULT_ACCEPTED  # taken, not applied
    _run(ap, ap.now, 3.0)
    assert ap.mode == FlightMode.POSITION and ap.state.pos == pytest.approx(here, abs=0.3)
    ap.flight.set_mode(FlightMode.HOLD, "test")  # MAVSDK's goto_location: Hold first
    assert _command(ap, sent, msg) == mav.MAV_RESULT_ACCEPTED
    # NaN latitude and longitude: only the altitude changes (COMMAND_LONG, AMSL)
    up = GCS.command_long_encode(1, 1, 192, 0, -1, 0, 0, NAN, NAN, NAN, HOME.alt_m + 20.0)
    _run(ap, ap.now, 25.0)
    assert ap.state.pos == pytest.approx([30.0, -20.0, -12.0], abs=0.5)
    assert _command(ap, sent, up) == mav.MAV_RESULT_ACCEPTED
    _run(ap, ap.now, 15.0)
    assert ap.state.pos == pytest.approx([30.0, -20.0, -20.0], abs=0.5)


def test_ardupilot_reposition_refusals_and_relative_altitude() -> None:
    ap, sent = _flying("ardupilot")
    lat, lon = TARGET.lat_deg, TARGET.lon_deg
    assert _command(ap, sent, _goto_int(0.0, 0.0, 500.0, 1)) == mav.MAV_RESULT_DENIED
    nan_point = GCS.command_long_encode(1, 1, 192, 0, -1, 1, 0, 0, NAN, NAN, 500.0)
    assert _command(ap, sent, nan_point) == mav.MAV_RESULT_DENIED
    ap.flight.set_mode(FlightMode.HOLD, "test")  # LOITER: not GUIDED, no flag
    assert _command(ap, sent, _goto_int(lat, lon, 500.0, 0)) == mav.MAV_RESULT_DENIED
    assert ap.mode == FlightMode.HOLD and ap.counters["reposition"] == 0
    # the flag switches to GUIDED; z 12 m above home in a relative frame
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert _command(ap, sent, _goto_int(lat, lon, 12.0, 1, rel)) == mav.MAV_RESULT_ACCEPTED
    assert ap.mode == FlightMode.OFFBOARD
    _run(ap, ap.now, 25.0)
    assert ap.state.pos == pytest.approx([30.0, -20.0, -12.0], abs=0.5)


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_hostile_repositions_never_move_the_vehicle(persona: str) -> None:
    """NaN/inf flags, points off the globe, a local frame, on the ground: nothing moves."""
    ap, sent = _flying(persona)
    ap.flight.set_mode(FlightMode.HOLD, "test")
    here = ap.state.pos.copy()
    inf = math.inf
    for msg in (
        GCS.command_long_encode(1, 1, 192, 0, -1, 1, 0, 0, 95.0, 8.0, 500.0),
        GCS.command_long_encode(1, 1, 192, 0, -1, 1, 0, 0, 47.0, 200.0, 500.0),
        GCS.command_long_encode(1, 1, 192, 0, -1, 1, 0, 0, inf, 8.0, 500.0),
        GCS.command_long_encode(1, 1, 192, 0, -1, 1, 0, 0, 47.3, inf, NAN),
        GCS.command_long_encode(1, 1, 192, 0, NAN, NAN, NAN, NAN, -91.0, 8.5, 500.0),
        GCS.command_long_encode(1, 1, 192, 0, inf, inf, inf, inf, 47.3, -inf, -inf),
        _goto_int(47.3, 8.5, 500.0, 1, mav.MAV_FRAME_LOCAL_NED),
    ):
        _command(ap, sent, msg)
    _run(ap, ap.now, 2.0)
    assert ap.state.pos == pytest.approx(here, abs=0.3)  # PX4: half a point is a pause
    assert persona == "px4" or ap.counters["reposition"] == 0
    landed = Autopilot(2, PERSONAS[persona](), HOME, SimAutopilotSettings(ready_after=1.0), 0.0)
    out: list[Message] = []
    landed.add_link("gcs", telemetry.Streams({}, 50.0), out.append)
    _run(landed, 0.0, 1.5)
    lat, lon, alt = TARGET.lat_deg, TARGET.lon_deg, TARGET.alt_m
    msg = GCS.command_int_encode(2, 1, 0, 192, 0, 0, -1, 1, 0, NAN, round(lat * 1e7),
                                 round(lon * 1e7), alt)  # fmt: skip
    landed.handle(_from_gcs(msg), "gcs", landed.now)
    _run(landed, landed.now, 3.0)
    assert landed.state.on_ground and landed.counters["reposition"] == 0


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_request_message_of_message_interval_and_the_log_list(persona: str) -> None:
    """REQUEST_MESSAGE(244) with param 2 the message: MESSAGE_INTERVAL then the ACK of 512
    (as GET_MESSAGE_INTERVAL); LOG_REQUEST_LIST: one LOG_ENTRY, num_logs 0."""
    ap = Autopilot(1, PERSONAS[persona](), HOME, SimAutopilotSettings(), 0.0)
    sent: list[Message] = []
    ap.add_link("gcs", telemetry.Streams({33: 4.0}, 50.0), sent.append)
    ap.handle(_from_gcs(GCS.command_long_encode(1, 1, 512, 0, 244, 33, 0, 0, 0, 0, 0)), "gcs", 1)
    (interval,) = [m for m in sent if m.get_type() == "MESSAGE_INTERVAL"]
    (ack,) = [m for m in sent if m.get_type() == "COMMAND_ACK"]
    assert (interval.message_id, interval.interval_us) == (33, 250000)
    assert (ack.command, ack.result) == (512, mav.MAV_RESULT_ACCEPTED)
    assert sent.index(interval) < sent.index(ack)
    sent.clear()
    ap.handle(_from_gcs(GCS.command_long_encode(1, 1, 512, 0, 244, NAN, 0, 0, 0, 0, 0)), "gcs", 1)
    assert [(m.get_type(), m.result) for m in sent] == [("COMMAND_ACK", mav.MAV_RESULT_DENIED)]
    sent.clear()
    ap.handle(_from_gcs(GCS.log_request_list_encode(1, 1, 0, 0xFFFF)), "gcs", 1.0)
    ap.handle(_from_gcs(GCS.log_request_list_encode(9, 1, 0, 0xFFFF)), "gcs", 1.0)  # not us
    (entry,) = sent
    assert entry.get_type() == "LOG_ENTRY" and (entry.num_logs, entry.last_log_num) == (0, 0)
