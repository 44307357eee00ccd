"""Our state on the bus: the message, its sequence, and when a pose is worth an early publish.

Between ticks the daemon watches the autopilot link; a pose that departs from what was
last published (beyond what its velocity predicts) is published at once, so neighbours
hear a surprise without waiting for our next tick; such a state (also one published at a
tick) carries the surprise flag, which is what wakes a neighbour between its ticks.
:func:`autopilot_status` is the autopilot's share of our status (mode, link, battery, GPS).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from companion.autopilot.interface import Autopilot, Telemetry
from companion.bus import codec
from companion.bus.codec import LeadInfo, StateMsg
from companion.publish_rule import publish_due, repeat_next
from companion.safety import OwnState
from companion.wallclock import wall_clock

SURPRISE_M = 0.25  # a pose this far from its published prediction is published at once
SURPRISE_MPS = 0.5
_M_PER_DEG = 111_319.49  # metres per degree of latitude (WGS-84 equatorial radius)


class Progress(NamedTuple):
    """The mission progress we publish beside the pose."""

    s: float
    centre_speed: float
    waypoint: int
    phase: int
    formed: bool
    in_ring: bool  # we fly the formation (not holding, landing or landed)
    lead: LeadInfo | None = None  # leader mode: our leader view (sent as version 3)
    slot: float | None = None  # path mode: our slot bearing, rad (sent as version 4)


class _Published(NamedTuple):
    at: float
    lat: float
    lon: float
    vn: float
    ve: float


def boot_id() -> int:
    """This daemon start's boot id: the wall-clock second, so a restart normally has a later
    id (compared modulo 2³², like sequences; how receivers order boots, also when a clock
    went back: :mod:`companion.boots`). A restart takes seconds, so two boots of one vehicle
    do not share a second."""
    return int(wall_clock()) & 0xFFFFFFFF


class StatePublisher:
    """Builds our state messages: a boot id per daemon start, then seq += 1 per message
    sent."""

    def __init__(self, vehicle: int, boot: int | None = None) -> None:
        self.vehicle = vehicle
        self.boot = boot_id() if boot is None else boot
        self.seq = 0  # of the last message sent
        self.sent_count = 0  # messages sent since this daemon started (the status reports it)
        self._last: _Published | None = None
        self._last_msg: StateMsg | None = None
        self._held = 0  # messages not sent since the last one sent
        self._repeat = False  # the last one sent was urgent or changed: the next goes out too

    def message(self, own: OwnState, t: Telemetry, progress: Progress, now: float) -> StateMsg:
        """The next message (the sequence advances when it is :meth:`sent`). It carries the
        surprise flag when ``t`` departs from the last published state's prediction
        (:meth:`surprised`): receivers wake for it between their ticks, and need not judge
        the departure themselves."""
        flags = (
            (codec.FORMED if progress.formed else 0)
            | (codec.ARMED if t.armed else 0)
            | (codec.OFFBOARD if t.in_offboard else 0)
            | (codec.IN_RING if progress.in_ring else 0)
            | (codec.SURPRISE if self.surprised(t, now) else 0)
        )
        return StateMsg(
            self.vehicle, self.boot, (self.seq + 1) & 0xFFFFFFFF, now, tuple(own.pos.tolist()),
            tuple(own.vel.tolist()), max(progress.s, 0.0), progress.centre_speed,
            progress.waypoint, progress.phase, flags, progress.lead, progress.slot,
        )  # fmt: skip

    def due(self, msg: StateMsg, urgent: bool, every: int, repeat: bool = False) -> bool:
        """Whether ``msg`` goes out (``publish_every`` = ``every``): each ``every``-th
        message, and at once one that is ``urgent`` (a surprise, or entering a neighbour's
        influence distance) or whose phase, waypoint or flags differ from the last sent;
        with ``repeat`` (``publish_repeat``) the message after such a one too. Between,
        receivers extrapolate the last one by its velocity, and a pose that departs from
        that prediction is a surprise."""
        last = self._last_msg
        changed = (
            last is None or msg.phase != last.phase or msg.waypoint != last.waypoint
            or bool((msg.flags ^ last.flags) & ~codec.SURPRISE)
        )  # fmt: skip
        if publish_due(every, self._held, urgent, changed, self._repeat):
            self._repeat = bool(repeat_next(repeat, True, urgent, changed))
            return True
        self._held += 1
        return False

    def sent(self, t: Telemetry, now: float, msg: StateMsg | None = None) -> None:
        """Remember what was just published (``msg``, from :meth:`message`), for
        :meth:`surprised` and :meth:`due`; the sequence advances to its."""
        self._last = _Published(now, t.lat, t.lon, t.vel[0], t.vel[1])
        if msg is not None:
            self.seq, self._last_msg, self._held = msg.seq, msg, 0
            self.sent_count += 1

    def surprised(self, t: Telemetry, now: float) -> bool:
        """The newest telemetry departs from the last published state's prediction.

        A flat approximation on raw latitude and longitude suffices for this decision (it
        runs at the telemetry rate); what is published is converted exactly.
        """
        last = self._last
        if last is None or not math.isfinite(t.lat + t.lon + t.vel[0] + t.vel[1]):
            return False
        dt = now - last.at
        dn = (t.lat - last.lat) * _M_PER_DEG - last.vn * dt
        de = (t.lon - last.lon) * _M_PER_DEG * math.cos(math.radians(last.lat)) - last.ve * dt
        return (
            math.hypot(dn, de) > SURPRISE_M
            or math.hypot(t.vel[0] - last.vn, t.vel[1] - last.ve) > SURPRISE_MPS
        )


def _known(x: float, digits: int) -> float | None:
    return round(x, digits) if math.isfinite(x) else None


def autopilot_status(autopilot: Autopilot, now: float) -> dict[str, Any]:
    """The autopilot's share of our :class:`~companion.bus.vocabulary.Status`: its mode,
    link health (up, s since its heartbeat), battery (V, %) and GPS (fix type, satellites);
    None for what it has not told us."""
    t = autopilot.telemetry
    age = now - t.heartbeat_at
    return {
        "mode": t.mode.value,
        "autopilot_link": autopilot.connected,
        "autopilot_age": _known(max(0.0, age), 2),
        "battery_v": _known(t.battery_v, 2),
        "battery_pct": _known(t.battery_pct, 1),
        "gps_fix": t.gps_fix if t.gps_fix >= 0 else None,
        "gps_sats": t.gps_sats if t.gps_sats >= 0 else None,
    }
