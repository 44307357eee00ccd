"""The swarm bus's vocabulary: every Zenoh key and every JSON format on it, in one place.

Keys (``<s>`` the swarm name; ``<id>`` a vehicle id, decimal 0–65535 without leading zeros):

| key | payload | published by |
|---|---|---|
| ``swarm/<s>/state/<id>`` | :mod:`companion.bus.codec` state | each daemon, every tick |
| ``swarm/<s>/sensed/<id>`` | :mod:`companion.bus.sensed_codec` JSON | each daemon with sensing |
| ``swarm/<s>/alive/<id>`` | liveliness token | each daemon, while it runs |
| ``swarm/<s>/cmd`` (all), ``…/cmd/<id>`` | ``{"cmd": "start", "id": "…"}`` | operator |
| ``swarm/<s>/status/<id>`` | JSON of :class:`Status` | each daemon, 2 Hz |

``cmd`` is one of :class:`~companion.mission.states.Command`'s values; ``id`` (optional, at
most 64 characters) is echoed as ``last_command_id`` in the statuses that acknowledge it.
Parsers never raise anything but :class:`FormatError` (with a ``reason`` for counters); a key
of the wrong form yields None.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, Protocol

import zenoh

from companion.bus.interface import OperatorCommand
from companion.mission.states import Command

Kind = Literal["state", "urgent", "sensed", "alive", "cmd", "status"]
MAX_VEHICLE = 65535  # the codec carries the id as a u16
MAX_COMMAND_BYTES = 1024
MAX_COMMAND_ID = 64
MAX_STATUS_BYTES = 8192
_FORBIDDEN = set("/*$?#")  # key-expression syntax: a swarm name is one plain chunk


class FormatError(ValueError):
    """A payload that is not of the vocabulary's format; ``reason`` names why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class _Sample(Protocol):
    """What :meth:`SwarmKeys.presence` reads of a Zenoh liveliness sample."""

    @property
    def key_expr(self) -> Any: ...

    @property
    def kind(self) -> zenoh.SampleKind: ...


@dataclass(frozen=True)
class SwarmKeys:
    """The key expressions of one swarm, and the one parser of the ids in them."""

    swarm: str

    def __post_init__(self) -> None:
        if not self.swarm or _FORBIDDEN & set(self.swarm):
            raise ValueError(f"swarm name {self.swarm!r}: one key chunk without / * $ ? #")

    @property
    def prefix(self) -> str:
        return f"swarm/{self.swarm}"

    def key(self, kind: Kind, vehicle: int) -> str:
        """``swarm/<s>/<kind>/<vehicle>`` (raises ValueError for an id out of range)."""
        if isinstance(vehicle, bool) or not isinstance(vehicle, int):
            raise ValueError(f"vehicle id {vehicle!r} is not an int")
        if not 0 <= vehicle <= MAX_VEHICLE:
            raise ValueError(f"vehicle id {vehicle} outside 0..{MAX_VEHICLE}")
        return f"{self.prefix}/{kind}/{vehicle}"

    def every(self, kind: Kind) -> str:
        """The wildcard ``swarm/<s>/<kind>/*`` (for ``cmd``: the per-vehicle commands only)."""
        return f"{self.prefix}/{kind}/*"

    def state(self, vehicle: int) -> str:
        return self.key("state", vehicle)

    def urgent(self, vehicle: int) -> str:
        """Where ``vehicle`` publishes a state again when it may be urgent to a neighbour (a
        surprise, or entering a neighbour's influence distance): what wakes a companion
        between its ticks (:mod:`companion.urgency`)."""
        return self.key("urgent", vehicle)

    def sensed(self, vehicle: int) -> str:
        """Where ``vehicle`` shares the obstacles it sensed."""
        return self.key("sensed", vehicle)

    def alive(self, vehicle: int) -> str:
        return self.key("alive", vehicle)

    def status(self, vehicle: int) -> str:
        return self.key("status", vehicle)

    def cmd(self, vehicle: int | None = None) -> str:
        """The command key of every vehicle (``vehicle`` None) or of one."""
        return f"{self.prefix}/cmd" if vehicle is None else self.key("cmd", vehicle)

    def vehicle_in(self, key: str, kind: Kind) -> int | None:
        """The id in ``swarm/<s>/<kind>/<id>``; None for any other key (another swarm or
        kind, more or fewer chunks, a non-canonical or out-of-range id)."""
        head, _, tail = key.rpartition("/")
        if head != f"{self.prefix}/{kind}" or not (0 < len(tail) <= 5):
            return None
        if not (tail.isascii() and tail.isdigit()) or (tail[0] == "0" and len(tail) > 1):
            return None
        vehicle = int(tail)
        return vehicle if vehicle <= MAX_VEHICLE else None

    def presence(self, sample: _Sample) -> tuple[int, bool] | None:
        """(vehicle id, present) of a liveliness sample on ``…/alive/<id>``; None for any
        other key."""
        vehicle = self.vehicle_in(str(sample.key_expr), "alive")
        if vehicle is None:
            return None
        return vehicle, sample.kind != zenoh.SampleKind.DELETE


# ------------------------------------------------------------------ operator commands
def encode_command(command: Command, cmd_id: str, expires: float) -> bytes:
    """The JSON of an operator command valid until ``expires`` (wall clock, UNIX s; raises
    ValueError for an id too long or an expiry that is not a finite number)."""
    if len(cmd_id) > MAX_COMMAND_ID:
        raise ValueError(f"command id longer than {MAX_COMMAND_ID} characters")
    if not math.isfinite(expires):
        raise ValueError("a command's expiry must be a finite time")
    body = {"cmd": command.value, "id": cmd_id, "expires": round(expires, 3)}
    return json.dumps(body, separators=(",", ":")).encode()


def decode_command(payload: bytes) -> OperatorCommand:
    """Parse an operator command; raises :class:`FormatError` (``oversize``, ``json``,
    ``shape``, ``unknown``, ``id``) for anything else."""
    if len(payload) > MAX_COMMAND_BYTES:
        raise FormatError("oversize")
    req = _json(payload)
    if not isinstance(req, dict) or not isinstance(req.get("cmd"), str):
        raise FormatError("shape")
    try:
        command = Command(req["cmd"])
    except ValueError:
        raise FormatError("unknown") from None
    cmd_id = req.get("id", "")
    if not isinstance(cmd_id, str) or not cmd_id or len(cmd_id) > MAX_COMMAND_ID:
        raise FormatError("id")
    expires = _real(req.get("expires"))
    if expires is None:  # not a number, NaN, ±inf, or an integer beyond a float's range
        raise FormatError("expiry")
    return OperatorCommand(command, cmd_id, expires)


# --------------------------------------------------------------------------- status
@dataclass(frozen=True)
class Status:
    """A daemon's status, published at 2 Hz: what an operator station shows and records."""

    vehicle: int
    state: str  # the daemon's state (``companion.mission.states.State`` value)
    reason: str = ""  # why it entered that state
    phase: int = 0  # mission phase
    s: float = 0.0  # m along the path
    formed: bool = False
    neighbours: int = 0  # fresh neighbours in the table
    last_command: str | None = None
    last_command_id: str | None = None  # the acknowledgement of an operator command
    rejects: Mapping[str, int] = field(default_factory=dict)  # counter → count, since start
    overruns: int = 0  # ticks that ended past their deadline
    ticks: int = 0
    early_ticks: int = 0  # extra ticks run on an urgent neighbour state (not in ``ticks``)
    zenoh_reopens: int = 0  # Zenoh sessions re-opened for a silent vehicle (link_watch)
    states_sent: int = 0  # our state messages published since start (``publish_every``)
    states_heard: int = 0  # neighbours' states taken in since start
    states_missed: int = 0  # neighbours' states lost on the way (gaps in their sequences)
    progress_held: str | None = None  # why the centre does not move on, while in transit
    obstacles: tuple[int, ...] = ()  # vehicles kept clear of, not ring members
    role: str = ""  # leader mode: "leader" or "follower"; "" in path mode
    leader: int | None = None  # leader mode: whom we take for the leader (None: nobody)
    hop: int | None = None  # leader mode: hop index from the leader (None: no fresh leader)
    # The autopilot as the daemon hears it (None: not known; older daemons send none of it).
    mode: str = ""  # its flight mode (``companion.autopilot.interface.FlightMode`` value)
    autopilot_link: bool = False  # a heartbeat within the link timeout
    autopilot_age: float | None = None  # s since its last heartbeat
    battery_v: float | None = None  # V
    battery_pct: float | None = None  # % of charge remaining
    gps_fix: int | None = None  # GPS_FIX_TYPE: 0 no GPS, 1 no fix, 2 2D, 3 3D, 4 DGPS, 5/6 RTK
    gps_sats: int | None = None  # satellites visible

    @property
    def missed_share(self) -> float | None:
        """Of the neighbours' states this daemon should have heard, the share lost on the
        way (None: none yet)."""
        expected = self.states_heard + self.states_missed
        return self.states_missed / expected if expected else None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["rejects"] = dict(self.rejects)
        return d

    def to_json(self) -> bytes:
        return json.dumps(self.to_dict()).encode()

    @classmethod
    def from_json(cls, payload: bytes) -> Status:
        """Parse and type-check; raises :class:`FormatError` (``oversize``, ``json``, ``shape``).
        Fields a sender left out take their defaults; unknown fields are ignored."""
        if len(payload) > MAX_STATUS_BYTES:
            raise FormatError("oversize")
        d = _json(payload)
        if not isinstance(d, dict) or "vehicle" not in d or "state" not in d:
            raise FormatError("shape")
        rejects = d.get("rejects", {})
        if not isinstance(rejects, dict) or not all(_is_count(v) for v in rejects.values()):
            raise FormatError("shape")
        s = d.get("s", 0.0)
        ok = (
            _is_int(d["vehicle"])
            and 0 <= d["vehicle"] <= MAX_VEHICLE
            and isinstance(d["state"], str)
            and isinstance(d.get("reason", ""), str)
            and all(_is_count(d.get(k, 0)) for k in _COUNTS)
            and (isinstance(s, float) or (_is_int(s) and _real(s) is not None))
            and isinstance(d.get("formed", False), bool)
            and all(
                d.get(k) is None or isinstance(d.get(k), str)
                for k in ("last_command", "last_command_id", "progress_held")
            )
            and isinstance(d.get("obstacles", []), list)
            and all(_is_int(v) for v in d.get("obstacles", []))
            and isinstance(d.get("role", ""), str)
            and all(d.get(k) is None or _is_int(d.get(k)) for k in ("leader", "hop"))
            and isinstance(d.get("mode", ""), str)
            and isinstance(d.get("autopilot_link", False), bool)
            and all(d.get(k) is None or _is_int(d.get(k)) for k in _AUTOPILOT_COUNTS)
        )
        if not ok:
            raise FormatError("shape")
        return cls(
            vehicle=d["vehicle"], state=d["state"], reason=d.get("reason", ""),
            phase=d.get("phase", 0), s=float(s), formed=d.get("formed", False),
            neighbours=d.get("neighbours", 0), last_command=d.get("last_command"),
            last_command_id=d.get("last_command_id"), rejects=dict(rejects),
            overruns=d.get("overruns", 0), ticks=d.get("ticks", 0),
            early_ticks=d.get("early_ticks", 0), zenoh_reopens=d.get("zenoh_reopens", 0),
            states_sent=d.get("states_sent", 0), states_heard=d.get("states_heard", 0),
            states_missed=d.get("states_missed", 0),
            progress_held=d.get("progress_held"), obstacles=tuple(d.get("obstacles", [])),
            role=d.get("role", ""), leader=d.get("leader"), hop=d.get("hop"),
            mode=d.get("mode", ""), autopilot_link=d.get("autopilot_link", False),
            autopilot_age=_real(d.get("autopilot_age")), battery_v=_real(d.get("battery_v")),
            battery_pct=_real(d.get("battery_pct")), gps_fix=d.get("gps_fix"),
            gps_sats=d.get("gps_sats"),
        )  # fmt: skip


MAX_COUNT = 2**53  # a status's counts: beyond this, not believed (exact as a float still)
_COUNTS = (
    "phase", "neighbours", "overruns", "ticks", "early_ticks", "zenoh_reopens", "states_sent",
    "states_heard", "states_missed",
)  # fmt: skip
_AUTOPILOT_COUNTS = ("gps_fix", "gps_sats")


def _real(x: object) -> float | None:
    """A finite number as a float; None for anything else (absent, null, a string, NaN, an
    integer beyond a float's range: JSON allows 4,300 digits, ``math.isfinite`` of such an
    integer raises OverflowError)."""
    if isinstance(x, int | float) and not isinstance(x, bool):
        try:
            if math.isfinite(x):
                return float(x)
        except OverflowError:
            return None
    return None


def _is_int(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_count(x: object) -> bool:
    """A count a daemon may report: a whole number from 0 to :data:`MAX_COUNT` (a status with
    a negative or absurd one is malformed: a share of two made-up counts overflowed float and
    stopped ``swarm monitor``)."""
    return isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= MAX_COUNT


def _json(payload: bytes) -> Any:
    try:
        return json.loads(payload)
    except (ValueError, RecursionError):  # JSONDecodeError and UnicodeDecodeError are both
        raise FormatError("json") from None
