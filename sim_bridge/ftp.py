"""MAVLink FTP (FILE_TRANSFER_PROTOCOL) as an autopilot without a file system answers it.

Pure: :func:`reply` turns a request payload into the reply payload. Nothing is served:
opening or listing gives FileNotFound, session resets are acknowledged, every other opcode
gets UnknownCommand, all as NAKs by the FTP spec (mavlink.io/en/services/ftp.html), so a
client (MAVProxy's parameter download) falls back to the plain parameter protocol at once.
"""

from __future__ import annotations

import struct

# Header: seq_number u16, session u8, opcode u8, size u8, req_opcode u8, burst_complete u8,
# padding u8, offset u32; then data.
_HEADER = struct.Struct("<HBBBBBBI")
PAYLOAD_LEN = 251

ACK, NAK = 128, 129
TERMINATE_SESSION, RESET_SESSIONS = 1, 2
LIST_DIRECTORY, OPEN_FILE_RO, OPEN_FILE_WO, CREATE_FILE = 3, 4, 11, 6
REMOVE_FILE, REMOVE_DIRECTORY, CALC_FILE_CRC32 = 8, 10, 14
READ_FILE, WRITE_FILE, BURST_READ_FILE = 5, 7, 15
# Error codes (the first data byte of a NAK).
FAIL, INVALID_SESSION, UNKNOWN_COMMAND, FILE_NOT_FOUND = 1, 4, 7, 10

_NOT_FOUND = {LIST_DIRECTORY, OPEN_FILE_RO, REMOVE_FILE, REMOVE_DIRECTORY, CALC_FILE_CRC32}
_NO_SESSION = {READ_FILE, WRITE_FILE, BURST_READ_FILE}


def reply(request: bytes | list[int]) -> bytes | None:
    """The reply payload (251 bytes) to a request payload; None for a reply (ACK/NAK) or a
    payload too short to carry a header."""
    raw = bytes(request)
    if len(raw) < _HEADER.size:
        return None
    seq, session, opcode, _size, _req, _burst, _pad, offset = _HEADER.unpack_from(raw)
    if opcode in (ACK, NAK):
        return None
    if opcode in (TERMINATE_SESSION, RESET_SESSIONS):
        kind, data = ACK, b""
    elif opcode in _NOT_FOUND:
        kind, data = NAK, bytes([FILE_NOT_FOUND])
    elif opcode in _NO_SESSION:
        kind, data = NAK, bytes([INVALID_SESSION])
    else:
        kind, data = NAK, bytes([UNKNOWN_COMMAND])
    header = _HEADER.pack((seq + 1) & 0xFFFF, session, kind, len(data), opcode, 0, 0, offset)
    return (header + data).ljust(PAYLOAD_LEN, b"\0")


def decode(payload: bytes | list[int]) -> tuple[int, int, int, int, bytes]:
    """(seq_number, opcode, req_opcode, size, data) of a payload, for tests and logs."""
    raw = bytes(payload)
    seq, _session, opcode, size, req, _b, _p, _off = _HEADER.unpack_from(raw)
    return seq, opcode, req, size, raw[_HEADER.size : _HEADER.size + size]
