"""Unsigned MAVLink 2 frames packed without pymavlink's generic per-message path.

:func:`pack_unsigned` returns byte for byte what ``msg.pack(encoder)`` returns for an
unsigned MAVLink 2 frame (the unit tests compare them), about twice as fast: the payload
straight from the message's own ``struct``, no header object, one CRC call. Messages with
array or text fields, and our own :class:`~sim_bridge.mavlink.ProtocolVersion`, go through
pymavlink. Unlike pymavlink it leaves no ``_msgbuf``/``_header`` on the message: callers
that keep messages (the wire tap) use pymavlink's path.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable
from typing import Any

from sim_bridge.mavlink import Encoder, Message, mav

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_MAGIC_V2 = 253

# message class → (field getter, msg id, CRC extra byte), or None: pymavlink packs it
_PLAN: dict[type, tuple[Callable[[Any], tuple[Any, ...]], int, bytes] | None] = {}


def _plan(cls: type) -> tuple[Callable[[Any], tuple[Any, ...]], int, bytes] | None:
    names: list[str] = list(getattr(cls, "ordered_fieldnames", []))
    simple = (
        cls.__module__ == mav.__name__
        and names
        and not any(getattr(cls, "array_lengths", [1]))
        and "char" not in getattr(cls, "fieldtypes", ["char"])
    )
    if not simple:
        return None
    get = operator.attrgetter(*names)
    getter = get if len(names) > 1 else (lambda m: (get(m),))
    return getter, int(cls.id), bytes((int(cls.crc_extra),))  # type: ignore[attr-defined]


def pack_unsigned(msg: Message, encoder: Encoder) -> bytes:
    """``msg`` as an unsigned MAVLink 2 frame with ``encoder``'s ids and sequence number."""
    cls = type(msg)
    try:
        plan = _PLAN[cls]
    except KeyError:
        plan = _PLAN[cls] = _plan(cls)
    if plan is None:
        return bytes(msg.pack(encoder))
    getter, msg_id, crc_extra = plan
    payload = msg.unpacker.pack(*getter(msg)).rstrip(b"\0") or b"\0"
    frame = _HEADER.pack(
        _MAGIC_V2, len(payload), 0, 0, encoder.seq, encoder.srcSystem, encoder.srcComponent,
        msg_id & 0xFFFF, msg_id >> 16,
    ) + payload  # fmt: skip
    crc = mav.x25crc(frame[1:] + crc_extra).crc
    return frame + _CRC.pack(crc)
