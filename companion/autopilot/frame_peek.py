"""One MAVLink 2 frame in a datagram, checked as pymavlink's parser would, left undecoded
(pure: no I/O, no signing).

The autopilot sends most of what the companion hears one frame to a datagram, and most of
it is the position, of which the driver reads seven fields. :func:`peek` reads a datagram's
header with pymavlink's own layout (the parser's ``mav20_unpacker``) and makes pymavlink's
``decode`` checks (length, incompat flags, a message id of the dialect, the CRC with its
CRC extra); :func:`fields` then unpacks the payload with the message's own pymavlink
``unpacker``, zero-extended as ``decode`` does. Anything else (two frames in a datagram, a
MAVLink 1 frame, a bad CRC, a cut frame, an unknown id) gives None, and pymavlink's parser
takes the datagram as before, so it is counted where it always was.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mav

_HEADER = mav.HEADER_LEN_V2
_CRC = 2
_SIGNATURE = mav.MAVLINK_SIGNATURE_BLOCK_LEN
_SIGNED = mav.MAVLINK_IFLAG_SIGNED

_MCRF4XX = getattr(mav, "mcrf4xx", None)  # fastcrc's, which pymavlink's x25crc calls when
# it is installed (pymavlink before its fastcrc support has no such name: its x25crc then)


def _x25crc(buf: bytes) -> int:
    """pymavlink's ``x25crc(buf).crc`` (without making its object when fastcrc is there)."""
    if _MCRF4XX is not None:
        return int(_MCRF4XX(buf, 0xFFFF))
    return int(mav.x25crc(buf).crc)


_CRC_EXTRA = {msgid: bytes((cls.crc_extra,)) for msgid, cls in mav.mavlink_map.items()}

Head = tuple[int, int, int, bool, int]  # message id, source system, component, signed, payload end


def peek(parser: Any, data: bytes) -> Head | None:
    """The header of ``data`` when it is exactly one sound MAVLink 2 frame of a message the
    dialect knows; None otherwise (the parser's to judge). ``parser``: a pymavlink
    ``MAVLink`` (its header and CRC layouts are used)."""
    n = len(data)
    if n < _HEADER + _CRC or data[0] != mav.PROTOCOL_MARKER_V2:
        return None
    _, mlen, incompat, _, _, src, comp, id_low, id_high = parser.mav20_unpacker.unpack_from(data)
    if incompat & ~_SIGNED:
        return None
    signed = bool(incompat & _SIGNED)
    end = _HEADER + mlen
    if n != end + _CRC + (_SIGNATURE if signed else 0):
        return None
    msgid = id_low | id_high << 16
    extra = _CRC_EXTRA.get(msgid)
    if extra is None:
        return None
    crc = _x25crc(data[1:end] + extra)
    if crc != parser.mav_csum_unpacker.unpack_from(data, end)[0] and not mav.MAVLINK_IGNORE_CRC:
        return None
    return msgid, src, comp, signed, end


def fields(msgtype: Any, data: bytes, end: int) -> tuple[Any, ...]:
    """The payload of a frame :func:`peek` passed, unpacked by ``msgtype``'s pymavlink
    ``unpacker`` in its wire order (MAVLink 2 cuts trailing zeros: put back, as pymavlink's
    ``decode`` does; bytes beyond the known fields are ignored, as there)."""
    unpacker = msgtype.unpacker
    payload = data[_HEADER:end]
    if len(payload) < unpacker.size:
        payload += bytes(unpacker.size - len(payload))
    return unpacker.unpack_from(payload)


def picker(msgtype: Any, names: Sequence[str]) -> Callable[[tuple[Any, ...]], tuple[Any, ...]]:
    """A function taking :func:`fields`' tuple to the fields ``names``, in that order
    (pymavlink's ``fieldnames`` and ``orders``; for messages without arrays only)."""
    if sum(msgtype.lengths) != len(msgtype.lengths):
        raise ValueError(f"{msgtype.msgname} has arrays")
    where = [msgtype.orders[msgtype.fieldnames.index(name)] for name in names]
    if len(where) == 1:  # itemgetter of one index gives the item, not a tuple
        (only,) = where
        return lambda values: (values[only],)
    return itemgetter(*where)
