"""MAVLink 2 signing of one simulated vehicle, as its link layer sees it.

One key per vehicle (from ``signing.key`` in the fleet file, or set by SETUP_SIGNING), one
pymavlink signing state per link (its own link id and outgoing timestamp), and one table of
stream timestamps shared by all the vehicle's links, so a frame replayed on another link
is as old as on the one it was heard on. Frames are parsed accepting everything; what an
unsigned (or badly signed) frame may still do is :meth:`VehicleSigning.refusal`'s to say:

* signing off (no key): everything, as on a real autopilot with no key;
* a link named in ``signing.unsigned_links``: everything (ArduPilot's channel 0, PX4's
  MAV_SIGN_CFG=1 USB link: a link where signing is not required);
* otherwise only the persona's unsigned allow-list (:data:`UNSIGNED_OK`).
"""

from __future__ import annotations

from typing import Any

from sim_bridge.mavlink import Encoder, Message, mav
from swarm_common.mavlink_signing import (
    carried_signature,
    datagram_parser,
    install,
    keep_current,
    new_signing,
    now_timestamp,
    read_key,
)

# Accepted unsigned even with signing on: PX4 (mavlink_sign_control.cpp) and ArduPilot
# (GCS_Signing.cpp) keep these for radios and traffic that cannot sign.
UNSIGNED_OK: dict[str, frozenset[int]] = {
    "px4": frozenset(
        {
            mav.MAVLINK_MSG_ID_HEARTBEAT,
            mav.MAVLINK_MSG_ID_RADIO_STATUS,
            mav.MAVLINK_MSG_ID_ADSB_VEHICLE,
            mav.MAVLINK_MSG_ID_COLLISION,
        }
    ),
    "ardupilot": frozenset({mav.MAVLINK_MSG_ID_RADIO_STATUS, mav.MAVLINK_MSG_ID_RADIO}),
}


def _accept_all(parser: Any, msg_id: int) -> bool:
    return True  # the parser keeps every frame; refusal() decides


def link_kind(name: str) -> str:
    """``api``, ``gcs``, or ``tcp`` for every TCP client (tcp1, tcp2, ...)."""
    return "tcp" if name.startswith("tcp") else name


class VehicleSigning:
    """The signing state of one vehicle's links."""

    def __init__(
        self, key: bytes | None, unsigned_ok: frozenset[int] = frozenset(),
        unsigned_links: frozenset[str] = frozenset(),
    ) -> None:  # fmt: skip
        self.key = key
        self.unsigned_ok = unsigned_ok
        self.unsigned_links = unsigned_links
        self._links: dict[str, Any] = {}
        self._streams: dict[tuple[int, int, int], int] = {}
        self._next_link_id = 0

    @classmethod
    def from_file(
        cls, pattern: str | None, vehicle: int, persona: str, unsigned_links: list[str]
    ) -> VehicleSigning:
        """``pattern`` with ``{id}`` as the vehicle index (None: signing off until a
        SETUP_SIGNING); raises ValueError when the key file is unusable."""
        key = read_key(pattern.replace("{id}", str(vehicle))) if pattern else None
        return cls(key, UNSIGNED_OK.get(persona, frozenset()), frozenset(unsigned_links))

    @property
    def on(self) -> bool:
        return self.key is not None

    def link(self, name: str) -> Any:
        """The pymavlink signing state of link ``name`` (made on first use)."""
        state = self._links.get(name)
        if state is None:
            state = new_signing(self.key, self._next_link_id)
            self._next_link_id = (self._next_link_id + 1) % 256
            state.stream_timestamps = self._streams
            state.allow_unsigned_callback = _accept_all
            self._links[name] = state
        return state

    def forget(self, name: str) -> None:
        self._links.pop(name, None)

    def parser(self, name: str) -> Any:
        """A parser for one datagram of link ``name``, verifying with its state."""
        return datagram_parser(self.link(name))

    def install(self, parser: Any, name: str) -> None:
        """Make a long-lived (TCP) parser verify with link ``name``'s state."""
        install(parser, self.link(name))

    def refusal(self, msg: Message, link: str) -> str | None:
        """The counter to count ``msg`` under if it is refused, else None."""
        if self.key is None or msg.get_signed() or link_kind(link) in self.unsigned_links:
            return None
        if msg.get_msgId() in self.unsigned_ok:
            return None
        return "bad_signature" if carried_signature(msg) else "unsigned_refused"

    def setup(self, msg: Message, sysid: int, armed: bool) -> str:
        """SETUP_SIGNING (already past :meth:`refusal`): a new key for every link, or an
        all-zero key and timestamp to switch signing off; refused while armed."""
        if msg.target_system not in (0, sysid):
            return "ignored_other_target"
        if armed:
            return "setup_signing_refused_armed"
        key = bytes(msg.secret_key)
        if not any(key) and msg.initial_timestamp == 0:
            self._apply(None, 0)
            return "signing_disabled"
        if len(key) != 32:
            return "setup_signing_rejected"
        self._apply(key, int(msg.initial_timestamp))
        return "signing_key_set"

    def _apply(self, key: bytes | None, timestamp: int) -> None:
        self.key = key
        self._streams.clear()
        for state in self._links.values():
            state.secret_key = key
            state.sign_outgoing = key is not None
            state.timestamp = max(timestamp, now_timestamp())

    def pack(self, msg: Message, encoder: Encoder, link: str) -> bytes:
        """``msg`` packed by ``encoder`` (its ids and sequence) and signed as link ``link``
        signs (not at all when signing is off)."""
        if self.key is None:  # every link's state is off: the encoder's own (off) packs alike
            return bytes(msg.pack(encoder))
        saved = encoder.signing
        encoder.signing = state = self.link(link)
        if state.sign_outgoing:
            keep_current(state)
        try:
            return bytes(msg.pack(encoder))
        finally:
            encoder.signing = saved
