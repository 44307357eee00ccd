"""Unsigned MAVLink 2 frames around pymavlink's own payloads, without its per-frame objects.

pymavlink's ``msg.pack(encoder)`` builds a header object, a bytearray, two CRC objects and
converts its protocol version string on every frame: about 5 µs, a fifth of the
simulator's cost per frame at 244 vehicles. :func:`frame` takes the payload from the same
generated ``pack`` (the message's field order, types and arrays are pymavlink's, untouched)
and only frames it: trailing zeros trimmed, the 10-byte header, CRC-16/MCRF4XX over header,
payload and CRC_EXTRA, exactly as pymavlink's ``MAVLink_message._pack`` does for an
unsigned MAVLink 2 frame (``tests/unit/test_sim_framing.py`` compares every message the
simulator sends, byte for byte). Signed frames stay pymavlink's (:mod:`sim_bridge.signing`).
"""

from __future__ import annotations

import struct
from typing import Any

from sim_bridge.mavlink import Message, mav

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_fast_crc: Any = getattr(mav, "mcrf4xx", None)  # fastcrc's, when pymavlink found it


def _crc16(data: bytes, crc: int) -> int:
    """CRC-16/MCRF4XX of ``data`` from ``crc`` (fastcrc's when pymavlink uses it)."""
    if _fast_crc is not None:
        return int(_fast_crc(data, crc))
    x = mav.x25crc()
    x.crc = crc
    x.accumulate(data)
    return int(x.crc)


def _payload_only(mav_: Any, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> Any:
    return payload


_EXTRA: dict[type, tuple[int, bytes]] = {}  # message class → (id, its CRC_EXTRA byte)


def payload(msg: Message) -> bytes:
    """The message's packed payload (untrimmed), from its own generated ``pack``."""
    d = msg.__dict__
    d["_pack"] = _payload_only  # the generated pack calls self._pack(mav, crc_extra, payload)
    try:
        return bytes(msg.pack(None))
    finally:
        del d["_pack"]


def frame(msg: Message, seq: int, sysid: int, compid: int) -> bytes:
    """``msg`` as an unsigned MAVLink 2 frame: the bytes ``msg.pack(encoder)`` gives with
    ``encoder`` (``seq``, ``sysid``, ``compid``) not signing."""
    body = payload(msg)
    n = len(body)
    while n > 1 and body[n - 1] == 0:  # MAVLink 2 drops trailing zero bytes (not the first)
        n -= 1
    cls = type(msg)
    ids = _EXTRA.get(cls)
    if ids is None:  # the class's, not msg.id: BATTERY_STATUS has a field named id
        ids = _EXTRA[cls] = (cls.id, bytes((cls.crc_extra,)))
    msg_id, extra = ids
    head = _HEADER.pack(253, n, 0, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16)
    buf = head + body[:n]
    return buf + _CRC.pack(_crc16(buf[1:] + extra, 0xFFFF))
