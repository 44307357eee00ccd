"""The autopilot link over pymavlink: heartbeat, telemetry, commands with ACK and retry.

Single-threaded and non-blocking: the daemon calls :meth:`MavlinkDriver.poll` every tick,
which drains what has arrived, resends commands whose ACK is late, and sends our own
HEARTBEAT (onboard computer, 1 Hz). Commands return at once; their outcome is read later
with :meth:`result`, so a command waiting for its ACK never stalls the setpoint stream.
"""

from __future__ import annotations

import math
import os
import struct
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.config import AutopilotConfig

PX4_OFFBOARD = (6, 0)
PX4_HOLD = (4, 3)
AP_GUIDED = 4
AP_BRAKE = 17
VELOCITY_ONLY = 0x0DC7  # ignore position, acceleration, yaw and yaw rate
YAW_IGNORE = 0x0400
YAW_MIN_SPEED = 0.5  # m/s: slower than this, the heading is held rather than turned


def yaw_for(mode: str, vn: float, ve: float) -> float | None:
    """The heading (rad) to command: along the horizontal velocity when so configured and
    moving, else None (hold the present heading)."""
    if mode == "velocity" and math.hypot(vn, ve) >= YAW_MIN_SPEED:
        return math.atan2(ve, vn)
    return None


_SENSORS_GPS = mav.MAV_SYS_STATUS_SENSOR_GPS
_PREARM = mav.MAV_SYS_STATUS_PREARM_CHECK


@dataclass
class Telemetry:
    """The newest of what the autopilot reported, with the monotonic time it arrived."""

    received: float = -math.inf
    lat: float = math.nan
    lon: float = math.nan
    alt: float = math.nan  # m AMSL
    vel: tuple[float, float, float] = (math.nan, math.nan, math.nan)  # NED m/s
    heartbeat_at: float = -math.inf
    armed: bool = False
    custom_mode: int = -1
    base_mode: int = 0
    landed_state: int = mav.MAV_LANDED_STATE_UNDEFINED
    health: int = 0
    gps_fix: int = 0
    home_alt: float = math.nan


@dataclass
class _Pending:
    command: int
    params: list[float]
    sent_at: float
    attempts: int


@dataclass
class MavlinkDriver:
    """One autopilot over one MAVLink connection."""

    cfg: AutopilotConfig
    clock: Any = time.monotonic
    telemetry: Telemetry = field(default_factory=Telemetry)
    counters: Counter[str] = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self.conn: Any = None
        self.target: int | None = self.cfg.system_id
        self.flavour: str | None = None  # "px4" or "ardupilot"
        self._pending: dict[int, _Pending] = {}
        self._results: dict[int, int] = {}
        self._next_heartbeat = -math.inf
        self._streams_requested = False
        self._tlog: Any = None

    # ------------------------------------------------------------------ connection
    def open(self) -> None:
        self.close()
        self.conn = mavutil.mavlink_connection(
            self.cfg.url, source_system=self.target or 1, source_component=self.cfg.component_id,
            dialect="ardupilotmega", autoreconnect=True,
        )  # fmt: skip
        if self.cfg.tlog:
            # pymavlink's UDP link does not write its logfile, so the tlog is kept here: each
            # message in either direction as an 8-byte big-endian µs timestamp and its frame.
            self._tlog = open(self.cfg.tlog, "ab")  # noqa: SIM115 (closed in close())
            self.conn.mav.set_send_callback(self._log)
        self._streams_requested = False

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
            self.conn = None
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None

    def _log(self, msg: Any) -> None:
        if self._tlog is not None:
            usec = int(time.time() * 1e6) & ~3
            self._tlog.write(struct.pack(">Q", usec) + bytes(msg.get_msgbuf()))

    def fileno(self) -> int | None:
        """The link's file descriptor, to wait on between ticks (None when closed)."""
        fd = getattr(self.conn, "fd", None)
        return fd if isinstance(fd, int) else None

    @property
    def connected(self) -> bool:
        return self.clock() - self.telemetry.heartbeat_at < self.cfg.link_timeout

    def ready(self) -> bool:
        """Pre-arm health and a GPS fix, as the autopilot itself reports them."""
        t = self.telemetry
        if self.flavour == "px4":
            return bool(t.health & _PREARM) and bool(t.health & _SENSORS_GPS)
        return t.gps_fix >= 3 and bool(t.health & _SENSORS_GPS)

    # ---------------------------------------------------------------------- polling
    def poll(self) -> None:
        """Drain incoming messages, resend late commands, send our heartbeat when due."""
        if self.conn is None:
            self.open()
        now = self.clock()
        for _ in range(1000):  # bounded: at most this many messages per tick
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            self._on_message(msg, now)
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self.conn.mav.heartbeat_send(
                mav.MAV_TYPE_ONBOARD_CONTROLLER,
                mav.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mav.MAV_STATE_ACTIVE,
            )
        for cmd, p in list(self._pending.items()):
            if now - p.sent_at >= self.cfg.command_timeout:
                if p.attempts > self.cfg.command_retries:
                    del self._pending[cmd]
                    self._results[cmd] = -1  # no ACK at all
                    self.counters["command_timeout"] += 1
                else:
                    self._send_command(p, now, confirmation=p.attempts)
        if self.connected and not self._streams_requested and self.flavour is not None:
            self.request_streams()
        if self._tlog is not None:
            self._tlog.flush()  # a tlog is for after a crash: keep it on disk

    def _on_message(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind != "BAD_DATA":
            self._log(msg)
        if kind == "BAD_DATA":
            self.counters["bad_data"] += 1
            return
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if kind == "HEARTBEAT" and comp == 1 and msg.type != mav.MAV_TYPE_GCS:
            if self.target is None:
                self.target = src
                self.conn.mav.srcSystem = src  # a companion shares its vehicle's system id
            if src != self.target:
                return
            self.flavour = (
                "px4"
                if msg.autopilot == mav.MAV_AUTOPILOT_PX4
                else (
                    "ardupilot" if msg.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA else "generic"
                )
            )
            t = self.telemetry
            t.heartbeat_at = now
            t.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            t.custom_mode, t.base_mode = int(msg.custom_mode), int(msg.base_mode)
            return
        if src != self.target or comp != 1:
            return
        t = self.telemetry
        if kind == "GLOBAL_POSITION_INT":
            t.lat, t.lon, t.alt = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0
            t.vel = (msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)
            t.received = now
        elif kind == "SYS_STATUS":
            t.health = int(msg.onboard_control_sensors_health)
        elif kind == "GPS_RAW_INT":
            t.gps_fix = int(msg.fix_type)
        elif kind == "EXTENDED_SYS_STATE":
            t.landed_state = int(msg.landed_state)
        elif kind == "HOME_POSITION":
            t.home_alt = msg.altitude / 1000.0
        elif kind == "COMMAND_ACK":
            p = self._pending.get(int(msg.command))
            if p is not None and msg.result != mav.MAV_RESULT_IN_PROGRESS:
                del self._pending[int(msg.command)]
                self._results[int(msg.command)] = int(msg.result)
        elif kind == "STATUSTEXT":
            self.counters["statustext"] += 1

    def request_streams(self) -> None:
        """Ask for the telemetry the daemon needs (a real ArduPilot streams little unasked)."""
        if self.flavour == "ardupilot":  # the stream groups it needs, before exact rates
            for stream, hz in (
                (mav.MAV_DATA_STREAM_POSITION, 20),
                (mav.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
                (mav.MAV_DATA_STREAM_EXTRA3, 5),
            ):
                self.conn.mav.request_data_stream_send(self.target, 1, stream, hz, 1)
        # What the daemon reads, at the rates it needs; what it does not read, turned down so
        # that parsing it costs nothing (PX4's onboard link streams ATTITUDE at 100 Hz).
        rates = {
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 20.0,
            mav.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
            mav.MAVLINK_MSG_ID_ATTITUDE: 2.0,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 2.0,
        }
        for msg_id, rate in rates.items():
            self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate, key=1000 + msg_id)
        self.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
        self._streams_requested = True

    # --------------------------------------------------------------------- commands
    def command(self, command: int, *params: float, key: int | None = None) -> None:
        """Send a COMMAND_LONG now; the ACK is awaited (and the command resent) by poll()."""
        p = _Pending(command, [*params, *([0.0] * (7 - len(params)))], 0.0, 0)
        self._pending[key if key is not None else command] = p
        self._results.pop(key if key is not None else command, None)
        self._send_command(p, self.clock(), confirmation=0)

    def _send_command(self, p: _Pending, now: float, confirmation: int) -> None:
        if self.conn is None or self.target is None:
            return
        self.conn.mav.command_long_send(self.target, 1, p.command, confirmation, *p.params)
        p.sent_at, p.attempts = now, p.attempts + 1
        self.counters["commands_sent"] += 1

    def pending(self, command: int) -> bool:
        return command in self._pending

    def result(self, command: int) -> int | None:
        """MAV_RESULT of the last ``command`` (−1: no ACK after the retries), or None."""
        return self._results.get(command)

    def set_offboard(self) -> None:
        if self.flavour == "px4":
            self.command(mav.MAV_CMD_DO_SET_MODE, 1, *PX4_OFFBOARD)
        else:
            self.command(mav.MAV_CMD_DO_SET_MODE, 1, AP_GUIDED, 0)

    def hold(self) -> None:
        if self.flavour == "px4":
            self.command(mav.MAV_CMD_DO_SET_MODE, 1, *PX4_HOLD)
        else:
            self.command(mav.MAV_CMD_DO_SET_MODE, 1, AP_BRAKE, 0)

    def arm(self) -> None:
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def takeoff(self, height: float) -> None:
        self.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, height)

    def land(self) -> None:
        self.command(mav.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)

    def return_home(self) -> None:
        self.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    def in_offboard(self) -> bool:
        cm = self.telemetry.custom_mode
        if self.flavour == "px4":
            return cm == (PX4_OFFBOARD[0] << 16)
        return cm == AP_GUIDED

    def send_velocity(self, vn: float, ve: float, vd: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED, velocity only, LOCAL_NED; yaw held (ignored) or
        along the velocity, as configured."""
        if self.conn is None or self.target is None:
            return
        yaw = yaw_for(self.cfg.yaw, vn, ve)
        mask = VELOCITY_ONLY if yaw is None else VELOCITY_ONLY & ~YAW_IGNORE
        self.conn.mav.set_position_target_local_ned_send(
            0, self.target, 1, mav.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, vn, ve, vd,
            0, 0, 0, yaw or 0.0, 0,
        )  # fmt: skip
        self.counters["setpoints_sent"] += 1
