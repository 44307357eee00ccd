"""The autopilot link over pymavlink: heartbeat, telemetry, commands with ACK and retry.

Single-threaded and non-blocking: the daemon calls :meth:`MavlinkDriver.poll` every tick,
which drains what has arrived, resends commands whose ACK is late, and sends our own
HEARTBEAT (onboard computer, 1 Hz). Requests return at once; their outcome is read later
with :meth:`MavlinkDriver.result`, so a command waiting for its ACK never stalls the
setpoint stream. What a mode number means, when the autopilot is ready and which streams
to ask for is the profile's (chosen by HEARTBEAT.autopilot), never this module's.

A rebooted autopilot (its positions' boot-time stamps step back) has lost what the link
set up: the streams are asked for again, the companion-loss parameters set and read back
again, and its health is read afresh before it counts as ready. Positions that stop while
the link lives (a stream request lost, a reboot quicker than ``link_timeout`` on an
autopilot that streams nothing unasked) make the driver ask for the streams again.
"""

from __future__ import annotations

import logging
import math
import os
import struct
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.autopilot.failsafe_setup import FailsafeSetup
from companion.autopilot.frame_peek import fields, peek, picker
from companion.autopilot.interface import (
    Autopilot,
    CommandResult,
    LandedState,
    Request,
    Telemetry,
)
from companion.autopilot.profiles import (
    UNIDENTIFIED,
    AutopilotProfile,
    Health,
    profile_for,
    with_position_rate,
)
from companion.autopilot.report_lag import ReportLag
from companion.autopilot.statustext import AutopilotTexts
from companion.autopilot.udp_link import PinnedUdp
from companion.autopilot.yaw import yaw_for
from companion.config import AutopilotConfig
from companion.diag_file import DiagnosticFile
from companion.wallclock import wall_clock
from swarm_common.mavlink_signing import (
    carried_signature,
    check_signature,
    install,
    keep_current,
    now_timestamp,
    read_key,
    refused_signature,
)

VELOCITY_ONLY = 0x0DC7  # ignore position, acceleration, yaw and yaw rate
YAW_IGNORE = 0x0400
_URL_PREFIXES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:", "/dev/", "COM")
_MAV_RESULT = {  # MAV_RESULT (common.xml; pymavlink's dialect lacks some names)
    0: CommandResult.ACCEPTED,
    1: CommandResult.TEMPORARILY_REJECTED,
    2: CommandResult.DENIED,
    3: CommandResult.UNSUPPORTED,
    4: CommandResult.FAILED,
    6: CommandResult.CANCELLED,
}
_MAV_RESULT_IN_PROGRESS = 5
SIGNING_LINK_ID = 1  # ours, in the signature of every frame we send

log = logging.getLogger("companion")

__all__ = ["MavlinkDriver", "yaw_for"]


def battery_from_sys_status(t: Telemetry, millivolts: int, remaining: int) -> None:
    """SYS_STATUS's battery: voltage in mV (UINT16_MAX: unknown), remaining % (-1: unknown)."""
    if millivolts != 0xFFFF:
        t.battery_v = millivolts / 1000.0
    if 0 <= remaining <= 100:
        t.battery_pct = float(remaining)


def battery_from_status(t: Telemetry, battery: int, cells_mv: list[int], remaining: int) -> None:
    """BATTERY_STATUS of the first battery: the sum of its known cell voltages (mV; UINT16_MAX
    unused; UINT16_MAX - 1 in the first cell: the pack's voltage is beyond 65.5 V), remaining
    % (-1: unknown). Other batteries are not shown."""
    if battery != 0:
        return
    known = [mv for mv in cells_mv if mv < 0xFFFE]
    if known:
        t.battery_v = sum(known) / 1000.0
    if 0 <= remaining <= 100:
        t.battery_pct = float(remaining)


def _landed(value: int) -> LandedState:
    try:
        return LandedState(value)
    except ValueError:
        return LandedState.UNDEFINED


@dataclass
class _Pending:
    command: int
    params: list[float]
    sent_at: float
    attempts: int


def autopilot_system_id(cfg: AutopilotConfig, vehicle: int | None) -> int | None:
    """The configured id, else PX4 SITL's convention (vehicle i is system i+1); None (the
    first autopilot heard) only when neither is known."""
    if cfg.system_id is not None:
        return cfg.system_id
    return vehicle + 1 if vehicle is not None and 0 <= vehicle < 255 else None


@dataclass
class MavlinkDriver:
    """One autopilot over one MAVLink connection.

    Trust: only HEARTBEATs of the autopilot's system id (see :func:`autopilot_system_id`),
    component 1, are believed; over UDP the source address that first sent one is pinned
    (:class:`~companion.autopilot.udp_link.PinnedUdp`): every other source is dropped
    unparsed and nothing is sent to it; after ``link_timeout`` without a message the pin
    is let go, so a restarted autopilot is found again. With ``signing_key``, every frame
    sent is signed and every unsigned or badly signed frame is dropped (counted).
    """

    cfg: AutopilotConfig
    clock: Callable[[], float] = time.monotonic
    telemetry: Telemetry = field(default_factory=Telemetry)
    counters: Counter[str] = field(default_factory=Counter)
    vehicle: int | None = None
    fast_path: bool = True  # False: every datagram through pymavlink's parser (see _shortcut)

    def __post_init__(self) -> None:
        self.conn: Any = None
        self.target: int | None = autopilot_system_id(self.cfg, self.vehicle)
        self.home_alt = math.nan  # m AMSL, from HOME_POSITION
        self._profile: AutopilotProfile = UNIDENTIFIED
        self._kind: int | None = None  # HEARTBEAT.autopilot of the target
        self._base_mode = 0
        self._custom_mode = 0
        self._sensors_health = 0
        self._sys_status_seen = False
        self._gps_fix = 0
        # Requests, and the stream commands (keyed "stream:<msg id>"), awaiting their ACK.
        self._pending: dict[Request | str, _Pending] = {}
        self._results: dict[Request, CommandResult] = {}
        self._next_heartbeat = -math.inf
        self._streams_requested = False
        self._streams_at = -math.inf  # when the streams were last asked for
        self._tlog: DiagnosticFile | None = None
        self.failsafe: FailsafeSetup | None = None  # the companion-loss parameters, per link
        self.texts = AutopilotTexts(f"autopilot {self.target or '?'}")  # its STATUSTEXTs
        self.report_lag = ReportLag()  # how much later than usual the positions arrive
        self._verdicts: dict[tuple[Any, ...], tuple[bool, str]] = {}  # readiness, by health
        self._setpoint: Any = None  # the SET_POSITION_TARGET_LOCAL_NED sent, fields updated
        self._heartbeat = mav.MAVLink_heartbeat_message(  # ours, always the same (packed anew)
            mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
            mav.MAV_STATE_ACTIVE, 3,
        )  # fmt: skip

    @property
    def profile(self) -> AutopilotProfile:
        return self._profile

    # ------------------------------------------------------------------ connection
    def open(self) -> None:
        """(Re)open the link; a URL pymavlink cannot open raises one clear ValueError."""
        self.close()
        url = self.cfg.url
        if not url.startswith(_URL_PREFIXES):
            raise ValueError(
                f"autopilot url {url!r} is not a pymavlink connection string "
                "(udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or /dev/DEVICE[,BAUD])"
            )
        key = read_key(self._key_path()) if self.cfg.signing_key else None
        try:
            if url.startswith(("udpin:", "udpout:")):
                listen = url.startswith("udpin:")
                self.conn = PinnedUdp(
                    url.split(":", 1)[1], listen, self.target or 1, self.cfg.component_id,
                    self.counters,
                )  # fmt: skip
            else:
                self.conn = mavutil.mavlink_connection(
                    url, source_system=self.target or 1, source_component=self.cfg.component_id,
                    dialect="ardupilotmega", autoreconnect=True,
                )  # fmt: skip
        except (ValueError, ImportError, OSError) as err:
            raise ValueError(f"autopilot url {url!r} cannot be opened: {err}") from None
        if key is not None:
            self.conn.setup_signing(
                key, sign_outgoing=True, link_id=SIGNING_LINK_ID,
                initial_timestamp=now_timestamp(wall_clock()),
            )  # fmt: skip
            install(self.conn.mav, self.conn.mav.signing)  # verify with the fixed check
        if self.cfg.tlog:
            # pymavlink's UDP link does not write its logfile, so the tlog is kept here: each
            # message in either direction as an 8-byte big-endian µs timestamp and its frame.
            self._tlog = DiagnosticFile(self.cfg.tlog, "tlog")
            self.conn.mav.set_send_callback(self._log)
        self._streams_requested = False

    def _key_path(self) -> str:
        path = self.cfg.signing_key or ""
        if "{id}" in path:
            if self.vehicle is None:
                raise ValueError(f"signing key {path}: {{id}} needs the vehicle id")
            path = path.replace("{id}", str(self.vehicle))
        return path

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
        """Anything of the autopilot's heard within ``link_timeout``: a stream that flows
        while a heartbeat or two is late (a starved simulator's were 3.4 s apart while its
        positions never paused 1.3 s) is a live link."""
        return self.clock() - self.telemetry.heard_at < self.cfg.link_timeout

    # ---------------------------------------------------------------------- polling
    def poll(self) -> None:
        """Drain incoming messages, resend late commands, send our heartbeat when due."""
        if self.conn is None:
            self.open()
        now = self.clock()
        signing = getattr(self.conn.mav, "signing", None)
        if signing is not None and signing.sign_outgoing:
            keep_current(signing, now_timestamp(wall_clock()))  # our stamps follow our clock
        pinned = isinstance(self.conn, PinnedUdp)
        if pinned:
            self.conn.refill(readable=False)
        self._drain(now)  # first: after a freeze of ours, the autopilot's backlog is waiting
        live = self.connected
        if pinned and self.conn.peer is not None and not live:
            self.conn.unpin()  # silent for link_timeout: whoever is the autopilot now
            self.counters["peer_unpinned"] += 1
            self._drain(now)
            live = self.connected
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self.conn.mav.send(self._heartbeat)
        if self._pending:
            self._resend(now)
        if (
            self._streams_requested
            and live
            and (now - max(self.telemetry.received, self._streams_at) > self.cfg.link_timeout)
        ):  # the link lives but no position comes: ask again (a request lost, a reboot)
            self._streams_requested = False
            self.counters["streams_requested_again"] += 1
        if live and not self._streams_requested and self._kind is not None:
            self.request_streams()
        self._configure_failsafe(now, live)
        if self._kind is not None:
            self._judge_readiness()
        if self._tlog is not None:
            self._tlog.flush()  # a tlog is for after a crash: keep it on disk

    def _resend(self, now: float) -> None:
        """Resend the commands whose ACK is late; give up on those out of retries."""
        for key, p in list(self._pending.items()):
            if now - p.sent_at >= self.cfg.command_timeout:
                if p.attempts > self.cfg.command_retries:
                    self._finish(key, CommandResult.NO_ANSWER)
                    self.counters["command_timeout"] += 1
                else:
                    self._send_command(p, now, confirmation=p.attempts)

    def _judge_readiness(self) -> None:
        """The autopilot's verdict (its profile's, from its health; judged once per health
        report), held back while the companion-loss parameters are not set."""
        t = self.telemetry
        key = (self._profile, self._sensors_health, self._gps_fix, self._sys_status_seen)
        verdict = self._verdicts.get(key)
        if verdict is None:
            health = Health.from_sys_status(self._sensors_health, self._gps_fix)
            if not self._sys_status_seen:
                health = Health(False, False, False, self._gps_fix)
            verdict = self._verdicts[key] = self._profile.readiness(health)
            if len(self._verdicts) > 64:  # bounded, whatever the autopilot reports
                self._verdicts = {key: verdict}
        t.ready, why = verdict
        t.not_ready_because = self.texts.explain(t.ready, why)
        if t.ready and (self.failsafe is None or not self.failsafe.done):
            t.ready = False  # never armed with the companion-loss behaviour unknown
            t.not_ready_because = (
                self.failsafe.why if self.failsafe else "configuring failsafe: no link"
            )

    def receive(self) -> None:
        """Only take in what arrived (between ticks): no resends, heartbeat, failsafe set-up
        or readiness, which the tick's :meth:`poll` does; nothing while the link is closed."""
        if self.conn is None:
            return
        if isinstance(self.conn, PinnedUdp):
            self.conn.refill(readable=True)  # the daemon's select said so
        self._drain(self.clock())

    def _drain(self, now: float) -> None:
        conn = self.conn
        if self.fast_path and self._tlog is None and isinstance(conn, PinnedUdp):
            take = self._shortcut
            for _ in range(1000):  # bounded: at most this many datagrams per call
                data = conn.recv()
                if not data:
                    return
                if not take(data, now):  # the parser's, then, message by message
                    for msg in conn.parse(data):
                        self._on_message(msg, now)
            return
        for _ in range(1000):  # bounded: at most this many messages per call
            msg = conn.recv_msg()
            if msg is None:
                break
            self._on_message(msg, now)

    def _configure_failsafe(self, now: float, live: bool) -> None:
        """Set the profile's companion-loss parameters, one PARAM_SET at a time, each until
        it is read back; afresh on every new link (a restarted autopilot is asked again)."""
        if not live or self._kind is None or self.conn is None:
            self.failsafe = None
            return
        if self.failsafe is None:
            wanted = self._profile.companion_loss_params(
                self.cfg.on_companion_loss, int(self.conn.mav.srcSystem)
            )
            cfg = self.cfg
            self.failsafe = FailsafeSetup(wanted, cfg.command_timeout, cfg.command_retries)
        had_refusal = bool(self.failsafe.refused)
        name = self.failsafe.due(now)
        if self.failsafe.refused and not had_refusal:
            self.counters["failsafe_param_refused"] += 1
        if name is not None and self.target is not None:
            carried, kind = self._profile.encode_param(name, self.failsafe.wanted[name])
            self.conn.mav.param_set_send(self.target, 1, name.encode(), carried, kind)
            self.counters["param_set_sent"] += 1

    def _on_message(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if not refused_signature(msg):
                self.counters["bad_data"] += 1
            elif carried_signature(msg):
                self.counters["bad_signature"] += 1
            else:
                self.counters["unsigned_refused"] += 1
            return
        self._log(msg)
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        pinned = not isinstance(self.conn, PinnedUdp) or self.conn.peer is not None
        if kind == "HEARTBEAT" and comp == 1 and msg.type != mav.MAV_TYPE_GCS:
            if self.target is None:
                self.target = src
                self.conn.mav.srcSystem = src  # a companion shares its vehicle's system id
                self.texts.name = f"autopilot {src}"
            if src != self.target:
                self.counters["other_system"] += 1
                return
            if not pinned:
                self.conn.pin(self.conn.last_address)
                self.counters["peer_pinned"] += 1
            if msg.autopilot != self._kind:
                self._kind = int(msg.autopilot)
                self._profile = profile_for(self._kind)
                self.failsafe = None  # another autopilot: its own parameters
            t = self.telemetry
            t.heartbeat_at = t.heard_at = now
            t.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            self._custom_mode, self._base_mode = int(msg.custom_mode), int(msg.base_mode)
            t.mode = self._profile.flight_mode(self._base_mode, self._custom_mode)
            return
        if src != self.target or comp != 1:
            return
        if not pinned:  # the autopilot's, but before its heartbeat told us where it is
            self.counters["before_pin"] += 1
            return
        self.telemetry.heard_at = now
        by_fields = _FIELD_READERS.get(kind)
        if by_fields is not None:
            read, names = by_fields
            read(self, now, *[getattr(msg, name) for name in names])
            return
        by_message = _MESSAGE_READERS.get(kind)
        if by_message is not None:
            by_message(self, msg, now)

    # What is read of each message: a few fields (_FIELD_READERS), or the message (_MESSAGE_
    # READERS). A field reader is given the same values by pymavlink's message and by
    # _shortcut's unpacked payload.
    def _position(
        self, now: float, stamp_ms: int, lat: int, lon: int, alt: int, vx: int, vy: int, vz: int
    ) -> None:
        t = self.telemetry
        t.lat, t.lon, t.alt = lat / 1e7, lon / 1e7, alt / 1000.0
        t.vel = (vx / 100.0, vy / 100.0, vz / 100.0)
        t.received = now
        t.lag = self.report_lag.update(now, stamp_ms / 1000.0)
        if self.report_lag.rebooted:
            self._rebooted(stamp_ms / 1000.0)

    def _sys_status(self, now: float, health: int, millivolts: int, remaining: int) -> None:
        self._sensors_health = int(health)
        self._sys_status_seen = True
        battery_from_sys_status(self.telemetry, int(millivolts), int(remaining))

    def _gps(self, now: float, fix_type: int, satellites: int) -> None:
        t = self.telemetry
        self._gps_fix = int(fix_type)
        t.gps_fix = self._gps_fix
        t.gps_sats = -1 if satellites == 255 else int(satellites)

    def _extended_state(self, now: float, landed_state: int) -> None:
        self.telemetry.landed = _landed(int(landed_state))

    def _read_battery(self, msg: Any, now: float) -> None:
        battery_from_status(
            self.telemetry, int(msg.id), list(msg.voltages), int(msg.battery_remaining)
        )

    def _read_home(self, msg: Any, now: float) -> None:
        self.home_alt = msg.altitude / 1000.0

    def _read_ack(self, msg: Any, now: float) -> None:
        self._on_ack(int(msg.command), int(msg.result))

    def _read_param(self, msg: Any, now: float) -> None:
        if self.failsafe is not None:
            name = str(msg.param_id).rstrip("\x00")
            value = self._profile.decode_param(float(msg.param_value), int(msg.param_type))
            self.failsafe.answer(name, value)

    def _read_text(self, msg: Any, now: float) -> None:
        self.counters["statustext"] += 1
        self.texts.heard(
            str(msg.text), int(msg.severity), now, int(getattr(msg, "id", 0) or 0),
            int(getattr(msg, "chunk_seq", 0) or 0),
        )  # fmt: skip

    def _shortcut(self, data: bytes, now: float) -> bool:
        """Take in a datagram without pymavlink's decode when it is one sound frame
        (:func:`~companion.autopilot.frame_peek.peek`) of the pinned autopilot's, correctly
        signed when signing is on, of a message read for a few fields or not at all: the
        same effect as :meth:`_on_message` on the decoded message. False (nothing done):
        the parser takes it, and whatever it would count is counted there."""
        conn = self.conn
        parser = conn.parser()
        head = peek(parser, data)
        if head is None:
            return False
        msgid, src, comp, signed, end = head
        if src != self.target or comp != 1 or conn.peer is None or msgid in _DECODED_IDS:
            return False
        signing = parser.signing
        if signing.secret_key is not None:
            if not signed or not check_signature(parser, data, src, comp):
                return False  # refused by the parser too, and counted there
            signing.goodsig_count += 1
        if signed:
            signing.sig_count += 1
        self.telemetry.heard_at = now
        fast = _FAST_READERS.get(msgid)
        if fast is not None:
            read, msgtype, pick = fast
            read(self, now, *pick(fields(msgtype, data, end)))
        return True

    def _rebooted(self, stamp: float) -> None:
        """The autopilot's clock stepped back (:class:`ReportLag`): a new boot, which has
        none of the streams or parameters this link set."""
        self.counters["autopilot_rebooted"] += 1
        log.warning(
            "autopilot %s rebooted (its clock went back to %.1f s): streams, "
            "companion-loss parameters and health are read again", self.target, stamp,
        )  # fmt: skip
        self.failsafe = None
        self._streams_requested = False
        self._sys_status_seen = False
        self._sensors_health = 0

    def _on_ack(self, command: int, result: int) -> None:
        if result == _MAV_RESULT_IN_PROGRESS:
            return
        for key, p in self._pending.items():  # the oldest waiting for this MAV_CMD
            if p.command == command:
                self._finish(key, _MAV_RESULT.get(result, CommandResult.FAILED))
                return

    def _finish(self, key: Request | str, result: CommandResult) -> None:
        del self._pending[key]
        if isinstance(key, Request):
            self._results[key] = result

    def request_streams(self) -> None:
        """Ask for the telemetry the profile names (a real ArduPilot streams little unasked)."""
        plan = with_position_rate(self._profile.streams(), self.cfg.position_rate_hz)
        if self.conn is not None and self.target is not None:
            for stream, hz in plan.data_streams.items():
                self.conn.mav.request_data_stream_send(self.target, 1, stream, int(hz), 1)
        for msg_id, rate in plan.message_rates.items():
            self._command(f"stream:{msg_id}", mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate)
        for msg_id in plan.request_once:
            self._command(f"message:{msg_id}", mav.MAV_CMD_REQUEST_MESSAGE, msg_id)
        self._streams_requested = True
        self._streams_at = self.clock()

    # --------------------------------------------------------------------- commands
    def request(self, what: Request, value: float = math.nan) -> None:
        """Start ``what`` unless an attempt at it is under way; NOT_SENT at once when there
        is no link, no target or the profile refuses it."""
        if what in self._pending:
            return
        spec = self._profile.command_for(what, value)
        if spec is None or self.conn is None or self.target is None or not self.connected:
            self._results[what] = CommandResult.NOT_SENT
            self.counters["command_not_sent"] += 1
            return
        for key, p in list(self._pending.items()):  # one ACK cannot tell two apart
            if isinstance(key, Request) and p.command == spec.command:
                self._finish(key, CommandResult.CANCELLED)
        self._command(what, spec.command, *spec.params)

    def _command(self, key: Request | str, command: int, *params: float) -> None:
        """Send a COMMAND_LONG now; the ACK is awaited (and the command resent) by poll()."""
        p = _Pending(command, [*params, *([0.0] * (7 - len(params)))], 0.0, 0)
        self._pending[key] = p
        if isinstance(key, Request):
            self._results.pop(key, None)
        self._send_command(p, self.clock(), confirmation=0)

    def _send_command(self, p: _Pending, now: float, confirmation: int) -> None:
        p.sent_at, p.attempts = now, p.attempts + 1
        if self.conn is None or self.target is None:
            return
        self.conn.mav.command_long_send(self.target, 1, p.command, confirmation, *p.params)
        self.counters["commands_sent"] += 1

    def pending(self, what: Request) -> bool:
        return what in self._pending

    def result(self, what: Request) -> CommandResult | None:
        return self._results.get(what)

    def send_velocity(self, vn: float, ve: float, vd: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED, velocity only, LOCAL_NED; yaw held (ignored) or
        along the velocity, as configured."""
        if self.conn is None or self.target is None:
            return
        yaw = yaw_for(self.cfg.yaw, vn, ve)
        m = self._setpoint
        if m is None or m.target_system != self.target:
            m = self._setpoint = mav.MAVLink_set_position_target_local_ned_message(
                0, self.target, 1, mav.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0, 0, 0, 0,
                0, 0, 0, 0.0, 0,
            )  # fmt: skip
        m.vx, m.vy, m.vz = vn, ve, vd  # only these change: pymavlink packs and signs it anew
        m.type_mask = VELOCITY_ONLY if yaw is None else VELOCITY_ONLY & ~YAW_IGNORE
        m.yaw = yaw or 0.0
        self.conn.mav.send(m)
        self.counters["setpoints_sent"] += 1


_FIELD_READERS: dict[str, tuple[Callable[..., None], tuple[str, ...]]] = {
    "GLOBAL_POSITION_INT": (
        MavlinkDriver._position, ("time_boot_ms", "lat", "lon", "alt", "vx", "vy", "vz"),
    ),
    "SYS_STATUS": (
        MavlinkDriver._sys_status,
        ("onboard_control_sensors_health", "voltage_battery", "battery_remaining"),
    ),
    "GPS_RAW_INT": (MavlinkDriver._gps, ("fix_type", "satellites_visible")),
    "EXTENDED_SYS_STATE": (MavlinkDriver._extended_state, ("landed_state",)),
}  # fmt: skip
_MESSAGE_READERS: dict[str, Callable[[MavlinkDriver, Any, float], None]] = {
    "BATTERY_STATUS": MavlinkDriver._read_battery,
    "HOME_POSITION": MavlinkDriver._read_home,
    "COMMAND_ACK": MavlinkDriver._read_ack,
    "PARAM_VALUE": MavlinkDriver._read_param,
    "STATUSTEXT": MavlinkDriver._read_text,
}
_TYPES = {cls.msgname: cls for cls in mav.mavlink_map.values()}
# Left to pymavlink's decode: the heartbeat and the messages read whole.
_DECODED_IDS = frozenset(_TYPES[kind].id for kind in ("HEARTBEAT", *_MESSAGE_READERS))
_FAST_READERS = {  # message id → its field reader, its pymavlink class, the fields' picker
    _TYPES[kind].id: (read, _TYPES[kind], picker(_TYPES[kind], names))
    for kind, (read, names) in _FIELD_READERS.items()
}


def _implements(driver: MavlinkDriver) -> Autopilot:
    return driver  # mypy checks that MavlinkDriver is an Autopilot
