"""A rebooted autopilot under a running companion (the pymavlink driver, loopback frames,
no simulator): what the link set up is set up again.

Before: an autopilot back within ``link_timeout`` (a restarted ``swarm sim``) kept the link
alive, so the driver went on believing the old boot's companion-loss parameters and
streams; an ArduPilot (nothing streamed unasked) then sent only heartbeats, and the
companion could call it ready to arm with none of its companion-loss parameters set.
"""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.autopilot.mavlink_driver import MavlinkDriver
from companion.config import AutopilotConfig
from tests.unit.test_autopilot_drivers import _FakeAutopilot, _free_port, _poll_until

HEALTH = mav.MAV_SYS_STATUS_PREARM_CHECK | mav.MAV_SYS_STATUS_SENSOR_GPS
ARDUPILOT_LOSS = ["GUID_TIMEOUT", "SYSID_MYGCS", "FS_GCS_TIMEOUT", "FS_GCS_ENABLE"]


class _Autopilot(_FakeAutopilot):
    """Answers PARAM_SETs, reports health and positions, and notes what it was asked."""

    def __init__(self, port: int) -> None:
        super().__init__(port)
        self.sock.setblocking(False)
        self.params_set: list[str] = []
        self.stream_requests = 0

    def serve(self, boot_s: float | None) -> None:
        self.heartbeat(mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 4, 1 | 16 | 64)
        self.send(mav.MAVLink_sys_status_message(*[HEALTH] * 3, *[0] * 10))
        self.send(mav.MAVLink_gps_raw_int_message(0, 3, 0, 0, 0, 70, 110, 0, 0, 12))
        if boot_s is not None:
            self.send(mav.MAVLink_global_position_int_message(
                int(boot_s * 1000), 473977420, 85455940, 488000, 0, 0, 0, 0, 0
            ))  # fmt: skip
        parser = mav.MAVLink(None)
        while True:
            try:
                data, _ = self.sock.recvfrom(4096)
            except BlockingIOError:
                return
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "PARAM_SET":
                    self.params_set.append(m.param_id)
                    self.send(mav.MAVLink_param_value_message(
                        m.param_id.encode(), m.param_value, m.param_type, 2, 0
                    ))  # fmt: skip
                elif m.get_type() == "REQUEST_DATA_STREAM":
                    self.stream_requests += 1


def _driver(port: int, link_timeout: float = 3.0) -> MavlinkDriver:
    cfg = AutopilotConfig(url=f"udpin:127.0.0.1:{port}", link_timeout=link_timeout)
    d = MavlinkDriver(cfg, vehicle=0)
    d.open()
    return d


def test_a_reboot_within_link_timeout_sets_streams_and_failsafe_again() -> None:
    port = _free_port()
    d, ap = _driver(port), _Autopilot(port)
    try:
        clock = {"boot": 100.0}

        def served_and(cond: object) -> bool:
            clock["boot"] += 0.02
            ap.serve(clock["boot"])
            return bool(callable(cond) and cond())

        assert _poll_until(d, lambda: served_and(lambda: d.telemetry.ready))
        assert ap.params_set == ARDUPILOT_LOSS and ap.stream_requests > 0
        asked = ap.stream_requests
        ap.params_set.clear()
        clock["boot"] = 0.5  # booted again, its link never silent for link_timeout
        assert _poll_until(d, lambda: served_and(lambda: not d.telemetry.ready), 1.0)
        assert d.counters["autopilot_rebooted"] == 1
        assert _poll_until(d, lambda: served_and(lambda: d.telemetry.ready))
        assert ap.params_set == ARDUPILOT_LOSS  # set and read back again before ready
        assert ap.stream_requests > asked
        assert d.counters["autopilot_rebooted"] == 1  # its clock runs on: once
    finally:
        ap.close()
        d.close()


def test_positions_that_stop_while_the_link_lives_are_asked_for_again() -> None:
    port = _free_port()
    d, ap = _driver(port, link_timeout=0.4), _Autopilot(port)
    try:
        boot = 100.0
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:  # streaming as asked
            boot += 0.02
            ap.serve(boot)
            d.poll()
            time.sleep(0.01)
        asked = ap.stream_requests
        assert asked > 0 and d.counters["streams_requested_again"] == 0
        # Heartbeats only (a lost request, or a reboot that forgot it): asked again.
        assert _poll_until(d, lambda: ap.serve(None) or ap.stream_requests > asked, 2.0)
        assert d.connected and d.counters["streams_requested_again"] >= 1
    finally:
        ap.close()
        d.close()
