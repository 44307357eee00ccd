"""The MAVLink mission protocol of one vehicle: plans stored, uploaded, listed and cleared.

I/O-free: :meth:`Missions.handle` takes a decoded MISSION_* message (already checked to be
for this vehicle) and returns the replies, built with the vehicle's encoder; the handler
sends them on the link the request came on. Mission, geofence and rally plans
(MAV_MISSION_TYPE 0, 1, 2) are kept apart, for the life of the process (a real autopilot
keeps them in storage across reboots). Items are stored as MISSION_ITEM_INT; a legacy
MISSION_ITEM (float latitude/longitude) is converted. Plans are stored, not flown.
Upload (mavlink.io/en/services/mission.html): MISSION_COUNT → MISSION_REQUEST_INT per item
→ MISSION_ACK; a request unanswered for :data:`RETRY_S` is sent again, up to
:data:`RETRIES` times, then the upload is cancelled.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sim_bridge.mavlink import Encoder, Message, mav

TYPES = (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY)
MAX_ITEMS = 500
RETRY_S = 1.0
RETRIES = 5
_GLOBAL_FRAMES = {
    mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}  # fmt: skip

Partner = tuple[int, int]  # (system id, component id) of the client


@dataclass(frozen=True)
class Item:
    """One stored plan item (MISSION_ITEM_INT fields; x, y degrees × 1e7 in global frames)."""

    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


@dataclass
class _Upload:
    partner: Partner
    link: str
    count: int
    items: list[Item] = field(default_factory=list)
    asked_at: float = 0.0
    retries: int = 0


class Missions:
    """Plans of one vehicle and the uploads in progress, one per plan type."""

    def __init__(self) -> None:
        self.plans: dict[int, list[Item]] = {t: [] for t in TYPES}
        self.current = 0  # MISSION_CURRENT of the mission plan
        self.uploads: dict[int, _Upload] = {}

    def handle(self, msg: Message, link: str, enc: Encoder, now: float) -> list[Message]:
        """The replies to one MISSION_* message from a client on ``link``."""
        kind = msg.get_type()
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", 0))
        if kind == "MISSION_CLEAR_ALL":
            return [self._clear(mtype, partner, enc)]
        if kind == "MISSION_SET_CURRENT":
            if 0 <= msg.seq < len(self.plans[mav.MAV_MISSION_TYPE_MISSION]):
                self.current = int(msg.seq)
                return [enc.mission_current_encode(self.current)]
            return []
        if kind == "MISSION_ACK":
            return []  # the end of a download: nothing to do
        if mtype not in TYPES:
            return [self._ack(partner, mtype, mav.MAV_MISSION_UNSUPPORTED, enc)]
        if kind == "MISSION_COUNT":
            return self._start_upload(int(msg.count), mtype, partner, link, enc, now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._take_item(msg, mtype, partner, enc, now)
        if kind == "MISSION_REQUEST_LIST":
            return [enc.mission_count_encode(*partner, len(self.plans[mtype]), mtype)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return [self._item(int(msg.seq), mtype, partner, kind == "MISSION_REQUEST", enc)]
        return []

    def resend_due(self, enc: Encoder, now: float) -> list[tuple[str, Message]]:
        """(link, message) of each upload request to ask again, or of its cancellation."""
        out = []
        for mtype, up in list(self.uploads.items()):
            if now - up.asked_at < RETRY_S:
                continue
            if up.retries >= RETRIES:
                del self.uploads[mtype]
                ack = self._ack(up.partner, mtype, mav.MAV_MISSION_OPERATION_CANCELLED, enc)
                out.append((up.link, ack))
                continue
            up.retries += 1
            up.asked_at = now
            out.append((up.link, self._request(up, mtype, enc)))
        return out

    # ------------------------------------------------------------------------ upload
    def _start_upload(
        self, count: int, mtype: int, partner: Partner, link: str, enc: Encoder, now: float
    ) -> list[Message]:
        self.uploads.pop(mtype, None)  # a new MISSION_COUNT restarts any upload
        if count > MAX_ITEMS:
            return [self._ack(partner, mtype, mav.MAV_MISSION_NO_SPACE, enc)]
        if count == 0:
            return [self._clear(mtype, partner, enc)]
        up = _Upload(partner, link, count, asked_at=now)
        self.uploads[mtype] = up
        return [self._request(up, mtype, enc)]

    def _take_item(
        self, msg: Message, mtype: int, partner: Partner, enc: Encoder, now: float
    ) -> list[Message]:
        up = self.uploads.get(mtype)
        if up is None or up.partner != partner:
            return []  # no upload from this client: ignored, as the spec says
        if int(msg.seq) != len(up.items):
            return [self._request(up, mtype, enc)]  # out of sequence: ask for the right one
        up.items.append(_item_of(msg))
        up.asked_at, up.retries = now, 0
        if len(up.items) < up.count:
            return [self._request(up, mtype, enc)]
        self.plans[mtype] = up.items
        if mtype == mav.MAV_MISSION_TYPE_MISSION:
            self.current = 0
        del self.uploads[mtype]
        return [self._ack(partner, mtype, mav.MAV_MISSION_ACCEPTED, enc)]

    def _request(self, up: _Upload, mtype: int, enc: Encoder) -> Message:
        return enc.mission_request_int_encode(*up.partner, len(up.items), mtype)

    # ---------------------------------------------------------------- download, clear
    def _item(self, seq: int, mtype: int, partner: Partner, legacy: bool, enc: Encoder) -> Message:
        plan = self.plans[mtype]
        if not 0 <= seq < len(plan):
            return self._ack(partner, mtype, mav.MAV_MISSION_INVALID_SEQUENCE, enc)
        it = plan[seq]
        current = int(mtype == mav.MAV_MISSION_TYPE_MISSION and seq == self.current)
        common = (*partner, seq, it.frame, it.command, current, it.autocontinue, *it.params)
        if legacy:
            scale = 1e-7 if it.frame in _GLOBAL_FRAMES else 1.0
            return enc.mission_item_encode(*common, it.x * scale, it.y * scale, it.z, mtype)
        return enc.mission_item_int_encode(*common, it.x, it.y, it.z, mtype)

    def _clear(self, mtype: int, partner: Partner, enc: Encoder) -> Message:
        if mtype == mav.MAV_MISSION_TYPE_ALL:
            cleared: tuple[int, ...] = TYPES
        elif mtype in TYPES:
            cleared = (mtype,)
        else:
            return self._ack(partner, mtype, mav.MAV_MISSION_UNSUPPORTED, enc)
        for t in cleared:
            self.plans[t] = []
            self.uploads.pop(t, None)
        self.current = 0 if mav.MAV_MISSION_TYPE_MISSION in cleared else self.current
        return self._ack(partner, mtype, mav.MAV_MISSION_ACCEPTED, enc)

    def _ack(self, partner: Partner, mtype: int, result: int, enc: Encoder) -> Message:
        return enc.mission_ack_encode(*partner, result, mtype)


def _item_of(msg: Message) -> Item:
    params = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":  # float fields: degrees in global frames
        scale = 1e7 if int(msg.frame) in _GLOBAL_FRAMES else 1.0
        x, y = _int32(x * scale), _int32(y * scale)
    return Item(int(msg.frame), int(msg.command), int(msg.autocontinue), params, int(x), int(y),
                float(msg.z))  # fmt: skip


def _int32(v: float) -> int:
    if v != v:  # NaN: unset
        return 0
    return max(-(2**31), min(2**31 - 1, round(v)))
