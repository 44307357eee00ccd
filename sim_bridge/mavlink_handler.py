"""The MAVLink side of one simulated autopilot: links, dispatch, commands, parameters.

I/O-free: :meth:`MavlinkHandler.handle` gets each decoded message and the link it came on;
outgoing messages go to each link's ``send`` callback. Commands become calls on the
:class:`~sim_bridge.flight.Flight` and are acknowledged with the MAV_RESULT it returns;
telemetry is sent when each link's :class:`~sim_bridge.telemetry.Streams` says it is due.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

from sim_bridge import ftp, param_file, telemetry
from sim_bridge.flight import Flight
from sim_bridge.mavlink import Message, mav
from sim_bridge.missions import Missions
from sim_bridge.modes import FlightMode
from sim_bridge.param_ranges import acceptable
from swarm_common.geodesy import geodetic_to_ned

COMPONENT = mav.MAV_COMP_ID_AUTOPILOT1
FORCE_DISARM = 21196  # ARM_DISARM param 2: disarm even in the air
PARAM_FILE = "@PARAM/param.pck"  # ArduPilot's parameters over FTP (sim_bridge.param_file)
INT32_MAX = (1 << 31) - 1  # COMMAND_INT x, y: unset
REPOSITION_CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
_RELATIVE_FRAMES = (mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_GLOBAL_FRAMES = (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT, *_RELATIVE_FRAMES)


@dataclass
class Link:
    """One MAVLink channel of the autopilot (the API port, the GCS port, a TCP client)."""

    name: str
    streams: telemetry.Streams
    send: Callable[[Message], None]


class MavlinkHandler:
    """Messages in, acknowledgements and telemetry out, for one system id."""

    def __init__(self, sysid: int, flight: Flight, counters: Counter[str], now: float) -> None:
        self.sysid = sysid
        self.flight = flight
        self.counters = counters
        self.encoder = mav.MAVLink(None, srcSystem=sysid, srcComponent=COMPONENT)
        self.links: dict[str, Link] = {}
        self.next_heartbeat = now
        self.missions = Missions()  # kept across reboots, as in a real autopilot's storage
        self.param_specs = flight.persona.all_params()
        self.text_id = 0  # the last STATUSTEXT chunk-sequence id used
        self.ftp: dict[str, ftp.FtpServer] = {}  # per link: its FTP session

    # --------------------------------------------------------------------------- sending
    def add_link(
        self, name: str, streams: telemetry.Streams, send: Callable[[Message], None]
    ) -> None:
        self.links[name] = Link(name, streams, send)

    def remove_link(self, name: str) -> None:
        self.links.pop(name, None)

    def _send(self, msg: Message, link: str | None = None) -> None:
        if self.flight.rebooting:
            return
        for lk in self.links.values() if link is None else (self.links[link],):
            lk.send(msg)

    def _emit(self, msg_id: int, link: str | None = None) -> None:
        self._send(telemetry.BUILDERS[msg_id](self.flight, self.encoder), link)

    def statustext(self, text: str, severity: int = mav.MAV_SEVERITY_WARNING) -> None:
        """One STATUSTEXT; a text over 50 bytes in chunks of one id (as PX4 and ArduPilot
        send them), the last one shorter than 50 bytes (so it is seen to end)."""
        data = text.encode()[:200]
        if len(data) <= 50:
            self._send(self.encoder.statustext_encode(severity, data))
            return
        self.text_id = self.text_id % 65535 + 1
        for seq in range(len(data) // 50 + 1):
            chunk = data[seq * 50 : (seq + 1) * 50]
            self._send(self.encoder.statustext_encode(severity, chunk, self.text_id, seq))

    def mode_changed(self) -> None:
        """A HEARTBEAT on every link at once, so clients see the new mode."""
        for lk in self.links:
            self._emit(telemetry.HEARTBEAT, lk)

    def _ack(self, msg: Message, command: int, result: int, link: str) -> None:
        self.counters[f"ack_{result}"] += 1
        self._send(
            self.encoder.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ),
            link,
        )

    def send_due(self, now: float) -> None:
        """Heartbeat and the telemetry due on each link at ``now``."""
        flight = self.flight
        flight.now = now
        if now < flight.rebooting_until:  # flight.rebooting
            return
        if now + 1e-9 >= self.next_heartbeat:
            self.next_heartbeat = max(self.next_heartbeat + 1.0, now + 0.5)
            self._emit(telemetry.HEARTBEAT)
        if self.missions.uploads:
            for name, msg in self.missions.resend_due(self.encoder, now):
                if name in self.links:
                    self._send(msg, name)
        if flight.faults.telemetry_frozen:
            return
        # A message due on several links in this step is built once and packed per link
        # (each its own sequence number and signature): the same bytes as one build each.
        # Not rebooting (above), and a send changes no link: each link's ``send`` directly.
        built: dict[int, Message] = {}
        builders, encoder = telemetry.BUILDERS, self.encoder
        for lk in self.links.values():
            due = lk.streams.due(now)
            if not due:
                continue
            send = lk.send
            for msg_id in due:
                msg = built.get(msg_id)
                if msg is None:
                    msg = built[msg_id] = builders[msg_id](flight, encoder)
                send(msg)

    def reboot(self, now: float) -> None:
        """Reboot the flight; the first heartbeat comes when it boots again."""
        self.flight.reboot(now)
        self.next_heartbeat = self.flight.boot_time

    # ------------------------------------------------------------------------ receiving
    def _for_us(self, msg: Message) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, self.sysid) or tc not in (0, COMPONENT):
            self.counters["ignored_other_target"] += 1
            return False
        return True

    def handle(self, msg: Message, link: str, now: float) -> None:
        """React to one decoded message that arrived on ``link``."""
        self.flight.now = now
        if self.flight.rebooting:
            return
        kind = msg.get_type()
        self.counters["rx"] += 1
        if kind in self.flight.persona.ignored_messages:
            self.counters["ignored_not_this_autopilot"] += 1
            return
        handler = _HANDLERS.get(kind)
        if handler is None:
            if kind.startswith("UNKNOWN") or kind == "BAD_DATA":
                self.counters["unknown_message"] += 1
            return
        handler(self, msg, link, now)

    def _on_command(self, msg: Message, link: str, now: float) -> None:
        if not self._for_us(msg):
            return
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            p += [float(msg.x), float(msg.y), float(msg.z)]
        else:
            p += [msg.param5, msg.param6, msg.param7]
        result = self._command(int(msg.command), p, msg, link, now)
        if result is not None:
            if result != mav.MAV_RESULT_ACCEPTED:
                self.counters["command_refused"] += 1
            self._ack(msg, int(msg.command), result, link)

    def _command(self, cmd: int, p: list[float], msg: Message, link: str, now: float) -> int | None:
        """The MAV_RESULT to acknowledge with, or None if already acknowledged."""
        flight = self.flight
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if not math.isfinite(p[0]) or p[0] not in (0.0, 1.0):
                return mav.MAV_RESULT_DENIED
            forced = math.isfinite(p[1]) and round(p[1]) == FORCE_DISARM
            return flight.request_arm(p[0] == 1.0, forced)
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            mode = flight.persona.mode_from_command(p[0], p[1], p[2])
            return mav.MAV_RESULT_DENIED if mode is None else flight.set_mode(mode, "command")
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return flight.takeoff(p[6])
        if cmd == mav.MAV_CMD_NAV_LAND:
            return flight.set_mode(FlightMode.LAND, "command")
        if cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return flight.set_mode(FlightMode.RTL, "command")
        if cmd == mav.MAV_CMD_NAV_LOITER_UNLIM:
            return flight.set_mode(FlightMode.HOLD, "command")
        if cmd == mav.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, msg)
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return mav.MAV_RESULT_DENIED
            return self.links[link].streams.set_interval(int(p[0]), p[1])
        if cmd == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            return self._message_interval(cmd, p[0], msg, link)
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE and p[0] == mav.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self._message_interval(cmd, p[1], msg, link)  # param 2: of which message
        if cmd in (
            mav.MAV_CMD_REQUEST_MESSAGE,
            mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            mav.MAV_CMD_REQUEST_PROTOCOL_VERSION,
            mav.MAV_CMD_GET_HOME_POSITION,
        ):
            return self._request_message(cmd, p[0], msg, link)
        if cmd == mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if not math.isfinite(p[0]) or int(p[0]) != 1:
                return mav.MAV_RESULT_DENIED
            if flight.armed:
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
            self._ack(msg, cmd, mav.MAV_RESULT_ACCEPTED, link)
            self.reboot(now)
            return None
        return mav.MAV_RESULT_UNSUPPORTED

    def _reposition(self, p: list[float], msg: Message) -> int:
        """DO_REPOSITION as COMMAND_LONG (params 5–7: degrees, m AMSL, as both autopilots
        take it) or COMMAND_INT (x, y in 1e7 degrees, INT32_MAX unset; z in its frame's
        altitude), handed to :meth:`Flight.reposition`."""
        lat, lon, alt = p[4], p[5], p[6]
        if msg.get_type() == "COMMAND_INT":
            frame = int(msg.frame)
            if frame not in _GLOBAL_FRAMES:
                return mav.MAV_RESULT_UNSUPPORTED
            lat = math.nan if msg.x == INT32_MAX else msg.x / 1e7
            lon = math.nan if msg.y == INT32_MAX else msg.y / 1e7
            if frame in _RELATIVE_FRAMES:
                alt += self.flight.home.alt_m
        change_mode = math.isfinite(p[1]) and bool(int(p[1]) & REPOSITION_CHANGE_MODE)
        return self.flight.reposition(lat, lon, alt, change_mode)

    def _message_interval(self, cmd: int, of: float, msg: Message, link: str) -> int | None:
        """MESSAGE_INTERVAL of message ``of`` on the link it was asked on, then the ACK of
        ``cmd`` (GET_MESSAGE_INTERVAL, or REQUEST_MESSAGE of MESSAGE_INTERVAL, as both
        autopilots send them); the values are the persona's."""
        if not math.isfinite(of) or not 0 <= of < 1 << 24:  # a message id is 24 bits
            return mav.MAV_RESULT_DENIED
        msg_id = int(of)
        interval = self.links[link].streams.interval.get(msg_id)
        us, result = self.flight.persona.message_interval(msg_id in telemetry.BUILDERS, interval)
        us = max(-(1 << 31), min(us, (1 << 31) - 1))  # interval_us is an int32 (C casts)
        # MESSAGE_INTERVAL.message_id is 16 bits: both autopilots' C code truncates it.
        self._send(self.encoder.message_interval_encode(msg_id & 0xFFFF, us), link)
        self._ack(msg, cmd, result, link)
        return None

    def _request_message(self, cmd: int, p1: float, msg: Message, link: str) -> int | None:
        wanted = {
            mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: telemetry.AUTOPILOT_VERSION,
            mav.MAV_CMD_GET_HOME_POSITION: telemetry.HOME_POSITION,
            mav.MAV_CMD_REQUEST_PROTOCOL_VERSION: telemetry.PROTOCOL_VERSION,
        }.get(cmd)
        if wanted is None:
            if not math.isfinite(p1):
                return mav.MAV_RESULT_DENIED
            wanted = int(p1)
        if wanted not in telemetry.BUILDERS:
            return mav.MAV_RESULT_UNSUPPORTED
        self._ack(msg, cmd, mav.MAV_RESULT_ACCEPTED, link)
        self._emit(wanted, link)
        return None  # acknowledged before the message, as PX4 does

    def _on_set_mode(self, msg: Message, link: str, now: float) -> None:
        if msg.target_system not in (0, self.sysid):
            self.counters["ignored_other_target"] += 1
            return
        mode = self.flight.persona.mode_from_custom(int(msg.base_mode), int(msg.custom_mode))
        if mode is not None:
            self.flight.set_mode(mode, "SET_MODE")

    def _on_setpoint(self, msg: Message, link: str, now: float) -> None:
        if not self._for_us(msg):
            return
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            msg = self._global_to_local(msg)
            if msg is None:
                self.counters["setpoint_rejected"] += 1
                return
        sp = self.flight.persona.decode_setpoint(msg, self.flight.state.yaw)
        if sp is None:
            self.counters["setpoint_rejected"] += 1
            return
        self.flight.take_setpoint(sp, now)

    def _global_to_local(self, msg: Message) -> Message | None:
        if msg.coordinate_frame not in (
            mav.MAV_FRAME_GLOBAL_INT,
            mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        ):
            return None
        home = self.flight.home
        use_pos = (int(msg.type_mask) & 0b111) != 0b111
        x = y = z = 0.0
        if use_pos:
            if not all(math.isfinite(v) for v in (msg.lat_int, msg.lon_int, msg.alt)):
                return None
            alt = msg.alt + (
                home.alt_m if msg.coordinate_frame != mav.MAV_FRAME_GLOBAL_INT else 0.0
            )
            x, y, z = geodetic_to_ned(msg.lat_int / 1e7, msg.lon_int / 1e7, alt, home)
        return mav.MAVLink_set_position_target_local_ned_message(
            msg.time_boot_ms, msg.target_system, msg.target_component, mav.MAV_FRAME_LOCAL_NED,
            msg.type_mask, x, y, z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw,
            msg.yaw_rate,
        )  # fmt: skip

    def _on_heartbeat(self, msg: Message, link: str, now: float) -> None:
        self.flight.heard_heartbeat(int(msg.get_srcSystem()), now)

    def _on_param(self, msg: Message, link: str, now: float) -> None:
        if not self._for_us(msg):
            return
        params = self.flight.params
        names = list(params)
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for i in range(len(names)):
                self._param_value(names[i], i, link)
            return
        if kind == "PARAM_REQUEST_READ":
            name = (
                msg.param_id
                if msg.param_index < 0
                else (names[msg.param_index] if msg.param_index < len(names) else None)
            )
        else:  # PARAM_SET
            name = msg.param_id
        if name not in params:
            self.counters["param_unknown"] += 1
            return
        if kind == "PARAM_SET":
            persona = self.flight.persona
            value = persona.decode_param(float(msg.param_value), self.param_specs[name].kind)
            if not acceptable(name, value):  # answered with the value kept
                self.counters["param_rejected"] += 1
            else:
                params[name] = value
        self._param_value(name, names.index(name), link)

    def _param_value(self, name: str, index: int, link: str) -> None:
        persona, params = self.flight.persona, self.flight.params
        spec = self.param_specs[name]
        carried = persona.encode_param(params[name], spec.kind)
        self._send(
            self.encoder.param_value_encode(name.encode(), carried, spec.kind, len(params), index),
            link,
        )

    def _on_request_data_stream(self, msg: Message, link: str, now: float) -> None:
        if not self._for_us(msg):
            return
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        groups = (
            telemetry.DATA_STREAMS.values()
            if msg.req_stream_id == mav.MAV_DATA_STREAM_ALL
            else [telemetry.DATA_STREAMS.get(msg.req_stream_id, ())]
        )
        for group in groups:
            for msg_id in group:
                self.links[link].streams.set_rate(msg_id, rate)

    def _on_mission(self, msg: Message, link: str, now: float) -> None:
        if self._for_us(msg):
            for reply in self.missions.handle(msg, link, self.encoder, now):
                self._send(reply, link)

    def _on_ftp(self, msg: Message, link: str, now: float) -> None:
        if msg.target_network != 0 or not self._for_us(msg):
            return
        server = self.ftp.setdefault(link, ftp.FtpServer(self._file))
        payloads = server.replies(msg.payload)
        if not payloads:
            self.counters["ftp_ignored"] += 1
        for payload in payloads:
            self._send(
                self.encoder.file_transfer_protocol_encode(
                    0, msg.get_srcSystem(), msg.get_srcComponent(), list(payload)
                ),
                link,
            )

    def _file(self, path: str) -> bytes | None:
        """What FTP reads at ``path``: the persona's parameter file, if it has one."""
        name, _, query = path.partition("?")
        if name != PARAM_FILE or not self.flight.persona.param_file:
            return None
        values = self.flight.params
        kinds = {k: spec.kind for k, spec in self.param_specs.items()}
        defaults = None
        if "withdefaults=1" in query.split("&"):
            defaults = {k: spec.default for k, spec in self.param_specs.items()}
        return param_file.encode(values, kinds, defaults)

    def _on_log_request_list(self, msg: Message, link: str, now: float) -> None:
        """No onboard logs are simulated: one LOG_ENTRY with ``num_logs`` 0 (what PX4's
        MavlinkLogHandler and ArduPilot's AP_Logger send when there are none; QGC asks on
        connecting and waits for it)."""
        if self._for_us(msg):
            self._send(self.encoder.log_entry_encode(0, 0, 0, 0, 0), link)

    def _on_ping(self, msg: Message, link: str, now: float) -> None:
        """PX4's ``handle_message_ping``: a request (target 0/0) is sent back on its link with
        its own ``seq`` and ``time_usec``, addressed to the sender; a PING addressed to us is
        an answer to one of ours (we send none); any other is not for us. (ArduPilot answers
        none: its persona ignores PING.)"""
        if msg.target_system != 0 or msg.target_component != 0:
            return
        self.counters["ping_answered"] += 1
        reply = self.encoder.ping_encode(
            msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self._send(reply, link)

    def _on_timesync(self, msg: Message, link: str, now: float) -> None:
        if msg.tc1 == 0:
            self._send(self.encoder.timesync_encode(int(now * 1e9), msg.ts1), link)


_MISSION_MESSAGES = (
    "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
    "MISSION_ACK",
)  # fmt: skip
_HANDLERS: dict[str, Callable[[MavlinkHandler, Message, str, float], None]] = {
    "HEARTBEAT": MavlinkHandler._on_heartbeat,
    "COMMAND_LONG": MavlinkHandler._on_command,
    "COMMAND_INT": MavlinkHandler._on_command,
    "SET_MODE": MavlinkHandler._on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": MavlinkHandler._on_setpoint,
    "SET_POSITION_TARGET_GLOBAL_INT": MavlinkHandler._on_setpoint,
    "PARAM_REQUEST_LIST": MavlinkHandler._on_param,
    "PARAM_REQUEST_READ": MavlinkHandler._on_param,
    "PARAM_SET": MavlinkHandler._on_param,
    "REQUEST_DATA_STREAM": MavlinkHandler._on_request_data_stream,
    **{kind: MavlinkHandler._on_mission for kind in _MISSION_MESSAGES},
    "FILE_TRANSFER_PROTOCOL": MavlinkHandler._on_ftp,
    "TIMESYNC": MavlinkHandler._on_timesync,
    "PING": MavlinkHandler._on_ping,
    "LOG_REQUEST_LIST": MavlinkHandler._on_log_request_list,
}
