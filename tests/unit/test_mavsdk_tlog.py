"""The MAVSDK driver's tlog against a fake autopilot on loopback (a real MAVSDK, no sim)."""

from __future__ import annotations

import os
import socket
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.autopilot.interface import Request
from companion.autopilot.mavsdk_driver import MavsdkDriver
from companion.config import AutopilotConfig


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_mavsdk_driver_logs_both_directions_of_its_link(tmp_path: Path) -> None:
    port, tlog = _free_port(), tmp_path / "vehicle0.tlog"
    d = MavsdkDriver(
        AutopilotConfig(driver="mavsdk", url=f"udpin:127.0.0.1:{port}", tlog=str(tlog))
    )
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    heard: Counter[str] = Counter()
    parser = mav.MAVLink(None)
    ap.setblocking(False)
    try:
        d.open()
        deadline = time.monotonic() + 30.0  # mavsdk_server's start, on a loaded host too
        asked = False
        while time.monotonic() < deadline and heard["COMMAND_LONG"] < 1:
            hb = enc.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 1, 0, 3)
            ap.sendto(hb.pack(enc), ("127.0.0.1", port))
            d.poll()
            if d.connected and not asked:
                d.request(Request.ARM)
                asked = True
            try:
                for m in parser.parse_buffer(ap.recv(4096)) or []:
                    if m.get_type() == "COMMAND_LONG" and m.command == 400:
                        heard["COMMAND_LONG"] += 1
            except BlockingIOError:
                pass
            time.sleep(0.05)
        assert heard["COMMAND_LONG"] >= 1, "MAVSDK never sent the arm command"
        time.sleep(0.2)
    finally:
        d.close()
        ap.close()
    log = mavutil.mavlink_connection(str(tlog))
    kinds: Counter[tuple[int, str]] = Counter()
    while (m := log.recv_match()) is not None:
        kinds[(m.get_srcComponent(), m.get_type())] += 1
        if m.get_type() == "COMMAND_LONG" and m.command == 400 and m.target_system == 1:
            kinds[(m.get_srcComponent(), "arm")] += 1
    assert kinds[(1, "HEARTBEAT")] > 2, kinds  # the autopilot's, forwarded
    assert kinds[(191, "HEARTBEAT")] >= 1, kinds  # MAVSDK's own
    assert kinds[(191, "arm")] >= 1, kinds  # ours, targeted at the autopilot
    assert kinds[(250, "PING")] == 0, kinds  # the claim is not a message of the link
