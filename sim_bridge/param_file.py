"""ArduPilot's parameter file, ``@PARAM/param.pck``, as its MAVLink FTP serves it (pure).

The format of ArduPilot's ``AP_Filesystem_Param`` (decoded by MAVProxy's ``param_ftp``):
a header ``<HHH`` (magic 0x671b, or 0x671c with defaults; the count in this file; the
total count), then per parameter one byte of type (low nibble: 1 int8, 2 int16, 3 int32,
4 float; high nibble: flags, bit 0 "a default follows"), one byte of name lengths (high
nibble: the new part's length − 1; low nibble: characters shared with the previous
name), the new part of the name, the value (little-endian) and, with defaults, the
default when it differs from the value. Zero bytes pad the file so that no entry straddles
a :data:`BLOCK` (the FTP read size), as ArduPilot and PX4 pad it; readers skip them.
PX4 serves the same file since PX4-Autopilot#28435 (main, August 2026).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping

from sim_bridge.mavlink import mav

MAGIC, MAGIC_DEFAULTS = 0x671B, 0x671C
MAX_NAME = 16
BLOCK = 239  # an FTP read's most data bytes
_INT8, _INT16, _INT32, _FLOAT = 1, 2, 3, 4
_FORMAT = {_INT8: "<b", _INT16: "<h", _INT32: "<i", _FLOAT: "<f"}
_PACKED_TYPE = {  # MAV_PARAM_TYPE → the file's type (unsigned ones in the next wider type)
    mav.MAV_PARAM_TYPE_INT8: _INT8,
    mav.MAV_PARAM_TYPE_UINT8: _INT16,
    mav.MAV_PARAM_TYPE_INT16: _INT16,
    mav.MAV_PARAM_TYPE_UINT16: _INT32,
    mav.MAV_PARAM_TYPE_INT32: _INT32,
}


def _common(a: bytes, b: bytes) -> int:
    n = 0
    while n < min(len(a), len(b), 15) and a[n] == b[n]:
        n += 1
    return min(n, len(b) - 1)  # at least one new character


def encode(
    values: Mapping[str, float],
    kinds: Mapping[str, int],
    defaults: Mapping[str, float] | None = None,
) -> bytes:
    """The file of ``values`` (name → value) of MAV_PARAM_TYPE ``kinds``, in their order;
    with ``defaults``, the 0x671c form carrying each default that differs from its value."""
    magic = MAGIC if defaults is None else MAGIC_DEFAULTS
    out = bytearray(struct.pack("<HHH", magic, len(values), len(values)))
    last = b""
    for name, value in values.items():
        raw = name.encode()[:MAX_NAME]
        kind = _PACKED_TYPE.get(kinds.get(name, mav.MAV_PARAM_TYPE_REAL32), _FLOAT)
        fmt = _FORMAT[kind]

        def packed(x: float, fmt: str = fmt, kind: int = kind) -> bytes:
            return struct.pack(fmt, x if kind == _FLOAT else round(x))

        default = None if defaults is None else defaults.get(name)
        flags = 1 if default is not None and packed(default) != packed(value) else 0
        common = _common(last, raw)
        entry = bytes([kind | flags << 4, (len(raw) - common - 1) << 4 | common])
        entry += raw[common:] + packed(value)
        if flags and default is not None:
            entry += packed(default)
        room = BLOCK - len(out) % BLOCK
        if len(entry) > room:
            out += bytes(room)  # to the next block: no entry straddles two reads
        out += entry
        last = raw
    return bytes(out)
