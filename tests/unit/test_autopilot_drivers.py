"""The pymavlink driver against a few real MAVLink frames on loopback (no simulator)."""

from __future__ import annotations

import math
import os
import socket
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.autopilot import make_autopilot
from companion.autopilot.interface import CommandResult, FlightMode, Request
from companion.autopilot.mavlink_driver import MavlinkDriver
from companion.autopilot.profiles import Px4Profile, UnknownProfile
from companion.config import AutopilotConfig
from companion.publisher import autopilot_status


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _FakeAutopilot:
    """Frames from system 1, component 1, sent to the driver's UDP port."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.addr = ("127.0.0.1", port)
        self.mav = mav.MAVLink(None, srcSystem=1, srcComponent=1)

    def send(self, msg: mav.MAVLink_message) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def heartbeat(self, autopilot: int, custom_mode: int, base_mode: int = 1) -> None:
        self.send(mav.MAVLink_heartbeat_message(2, autopilot, base_mode, custom_mode, 3, 3))

    def answer_params(self, refuse: frozenset[str] = frozenset()) -> list[str]:
        """Take every PARAM_SET that arrived and read it back (as PX4 and ArduPilot do), or
        for the names in ``refuse`` read back 0; the names set, in order."""
        self.sock.setblocking(False)
        parser = mav.MAVLink(None)
        names = []
        while True:
            try:
                data, _ = self.sock.recvfrom(4096)
            except BlockingIOError:
                return names
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "PARAM_SET":
                    value = 0.0 if m.param_id in refuse else m.param_value
                    self.send(
                        mav.MAVLink_param_value_message(
                            m.param_id.encode(), value, m.param_type, 2, 0
                        )
                    )
                    names.append(m.param_id)

    def close(self) -> None:
        self.sock.close()


def _poll_until(driver: MavlinkDriver, cond: object, timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        driver.poll()
        if callable(cond) and cond():
            return True
        time.sleep(0.01)
    return False


def _answered_and_ready(d: MavlinkDriver, ap: _FakeAutopilot) -> bool:
    ap.answer_params()
    return d.telemetry.ready


def _answered_and_failsafe_done(d: MavlinkDriver, ap: _FakeAutopilot) -> bool:
    ap.answer_params()
    return d.failsafe is not None and d.failsafe.done


def test_a_bad_url_is_one_clear_value_error() -> None:
    for url in ("bogus", "udpin:127.0.0.1", "udpin:no.such.host.invalid:14540"):
        d = make_autopilot(AutopilotConfig(url=url))
        with pytest.raises(ValueError, match="autopilot url") as err:
            d.open()
        assert url in str(err.value) and "\n" not in str(err.value)


def test_requests_before_a_link_are_not_sent() -> None:
    d = MavlinkDriver(AutopilotConfig(url=f"udpin:127.0.0.1:{_free_port()}"))
    d.open()
    try:
        d.request(Request.ARM)
        assert not d.pending(Request.ARM)
        assert d.result(Request.ARM) is CommandResult.NOT_SENT
        assert isinstance(d.profile, UnknownProfile)
        assert not d.telemetry.ready and d.telemetry.not_ready_because
    finally:
        d.close()


def test_heartbeat_picks_the_profile_and_the_mode_and_an_unknown_refuses() -> None:
    port = _free_port()
    d = MavlinkDriver(AutopilotConfig(url=f"udpin:127.0.0.1:{port}", command_retries=0))
    d.open()
    ap = _FakeAutopilot(port)
    try:
        ap.heartbeat(mav.MAV_AUTOPILOT_PX4, 6 << 16)
        assert _poll_until(d, lambda: isinstance(d.profile, Px4Profile))
        assert d.telemetry.mode is FlightMode.OFFBOARD and d.telemetry.in_offboard
        assert not d.telemetry.ready and "SYS_STATUS" in d.telemetry.not_ready_because
        health = mav.MAV_SYS_STATUS_PREARM_CHECK | mav.MAV_SYS_STATUS_SENSOR_GPS
        ap.send(
            mav.MAVLink_sys_status_message(health, health, health, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        )
        assert _poll_until(d, lambda: "failsafe" in d.telemetry.not_ready_because)
        assert not d.telemetry.ready  # healthy, but the companion-loss parameters are unset
        assert _poll_until(d, lambda: _answered_and_ready(d, ap))

        d.request(Request.HOLD)
        assert d.pending(Request.HOLD)
        ap.send(mav.MAVLink_command_ack_message(mav.MAV_CMD_DO_SET_MODE, 1))
        assert _poll_until(d, lambda: not d.pending(Request.HOLD))
        assert d.result(Request.HOLD) is CommandResult.TEMPORARILY_REJECTED
        d.request(Request.ARM)  # no answer comes: after its one retry, NO_ANSWER
        assert _poll_until(d, lambda: d.result(Request.ARM) is not None, 3.0)
        assert d.result(Request.ARM) is CommandResult.NO_ANSWER

        ap.heartbeat(mav.MAV_AUTOPILOT_GENERIC, 4)  # GUIDED's number, but not ArduPilot
        assert _poll_until(d, lambda: isinstance(d.profile, UnknownProfile))
        assert d.telemetry.mode is FlightMode.UNKNOWN and not d.telemetry.ready
        assert d.telemetry.not_ready_because == (
            "autopilot type 0 is not supported: refusing to fly"
        )
        d.request(Request.OFFBOARD)
        assert d.result(Request.OFFBOARD) is CommandResult.NOT_SENT
    finally:
        ap.close()
        d.close()


def test_ardupilot_is_ready_only_from_its_prearm_bit_and_says_why_not() -> None:
    port = _free_port()
    d = MavlinkDriver(AutopilotConfig(url=f"udpin:127.0.0.1:{port}"))
    d.open()
    ap = _FakeAutopilot(port)
    try:
        ap.heartbeat(mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 1 | 16 | 64)
        assert _poll_until(d, lambda: d.profile.name == "ardupilot")
        gps = mav.MAV_SYS_STATUS_SENSOR_GPS  # a fix, healthy GPS; the EKF still settling
        ap.send(mav.MAVLink_sys_status_message(gps, gps, gps, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        ap.send(mav.MAVLink_gps_raw_int_message(0, 3, 0, 0, 0, 70, 110, 0, 0, 12))
        ap.send(mav.MAVLink_statustext_message(2, b"PreArm: Need Position Estimate"))
        assert _poll_until(d, lambda: "Need Position Estimate" in d.telemetry.not_ready_because)
        assert "pre-arm" in d.telemetry.not_ready_because and not d.telemetry.ready
        # The companion-loss parameters set: still not ready, for want of the pre-arm bit.
        assert _poll_until(d, lambda: _answered_and_failsafe_done(d, ap))
        assert not d.telemetry.ready
        health = gps | mav.MAV_SYS_STATUS_PREARM_CHECK
        ap.send(
            mav.MAVLink_sys_status_message(health, health, health, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        )
        assert _poll_until(d, lambda: _answered_and_ready(d, ap))
        assert "Need Position" not in d.telemetry.not_ready_because
    finally:
        ap.close()
        d.close()


def test_battery_and_gps_are_read_from_the_autopilots_telemetry() -> None:
    port = _free_port()
    d = MavlinkDriver(AutopilotConfig(url=f"udpin:127.0.0.1:{port}"))
    d.open()
    ap = _FakeAutopilot(port)
    try:
        ap.heartbeat(mav.MAV_AUTOPILOT_PX4, 0)
        assert _poll_until(d, lambda: d.profile.name == "px4")
        t = d.telemetry
        assert math.isnan(t.battery_v) and (t.gps_fix, t.gps_sats) == (-1, -1)
        # SYS_STATUS: 15.84 V, 63 %.
        ap.send(mav.MAVLink_sys_status_message(0, 0, 0, 0, 15840, 900, 63, 0, 0, 0, 0, 0, 0))
        ap.send(mav.MAVLink_gps_raw_int_message(0, 3, 0, 0, 0, 70, 110, 0, 0, 11))
        assert _poll_until(d, lambda: t.gps_sats == 11 and t.battery_pct == 63.0)
        assert (t.battery_v, t.gps_fix) == (15.84, 3)
        # BATTERY_STATUS of battery 0: four cells of 3.9 V, 58 %; of battery 1: ignored.
        cells = [3900] * 4 + [65535] * 6
        ap.send(mav.MAVLink_battery_status_message(1, 0, 0, 0, cells, 0, 0, 0, 10))
        ap.send(mav.MAVLink_battery_status_message(0, 0, 0, 0, cells, 0, 0, 0, 58))
        assert _poll_until(d, lambda: t.battery_pct == 58.0)
        assert t.battery_v == pytest.approx(15.6)
        # Unknown values keep what was known: UINT16_MAX volts, -1 %, 255 satellites.
        ap.send(mav.MAVLink_sys_status_message(0, 0, 0, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0))
        ap.send(mav.MAVLink_gps_raw_int_message(0, 1, 0, 0, 0, 70, 110, 0, 0, 255))
        assert _poll_until(d, lambda: t.gps_fix == 1)
        assert (t.battery_v, t.battery_pct, t.gps_sats) == (pytest.approx(15.6), 58.0, -1)
        status = autopilot_status(d, time.monotonic())
        assert status["mode"] == "other" and status["autopilot_link"] is True
        assert status["autopilot_age"] is not None and 0.0 <= status["autopilot_age"] < 2.0
        assert (status["battery_v"], status["battery_pct"]) == (15.6, 58.0)
        assert (status["gps_fix"], status["gps_sats"]) == (1, None)
    finally:
        ap.close()
        d.close()


def test_autopilot_status_before_any_heartbeat_is_unknown() -> None:
    d = MavlinkDriver(AutopilotConfig(url="udpin:127.0.0.1:9"))
    assert autopilot_status(d, time.monotonic()) == {
        "mode": "unknown", "autopilot_link": False, "autopilot_age": None, "battery_v": None,
        "battery_pct": None, "gps_fix": None, "gps_sats": None,
    }  # fmt: skip
