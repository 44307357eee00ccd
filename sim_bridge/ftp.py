"""MAVLink FTP (FILE_TRANSFER_PROTOCOL) as an autopilot with a few read-only files answers it.

Pure: :meth:`FtpServer.replies` turns a request payload into the reply payloads. Files
come from the server's ``source`` (path → contents, read when opened, so a reader sees
one snapshot; ArduPilot's ``@PARAM/param.pck`` is built from the parameters then). One
session: OpenFileRO of a file the source has is acknowledged with its size; ReadFile and
BurstReadFile read it (a burst is every chunk to the end, at most :data:`BURST_CHUNKS`,
the last marked burst-complete; reading at the end is a NAK EndOfFile);
TerminateSession and ResetSessions close it. Opening or listing anything else gives
FileNotFound, reading with no file open InvalidSession, every other opcode
UnknownCommand, all as NAKs by the FTP spec (mavlink.io/en/services/ftp.html), so a
client (MAVProxy's parameter download) falls back to the plain parameter protocol at once.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

# Header: seq_number u16, session u8, opcode u8, size u8, req_opcode u8, burst_complete u8,
# padding u8, offset u32; then data.
_HEADER = struct.Struct("<HBBBBBBI")
PAYLOAD_LEN = 251
MAX_DATA = PAYLOAD_LEN - _HEADER.size  # 239
BURST_CHUNKS = 64  # a burst's most replies; the client asks again for the rest

ACK, NAK = 128, 129
TERMINATE_SESSION, RESET_SESSIONS = 1, 2
LIST_DIRECTORY, OPEN_FILE_RO, OPEN_FILE_WO, CREATE_FILE = 3, 4, 11, 6
REMOVE_FILE, REMOVE_DIRECTORY, CALC_FILE_CRC32 = 8, 10, 14
READ_FILE, WRITE_FILE, BURST_READ_FILE = 5, 7, 15
# Error codes (the first data byte of a NAK).
FAIL, INVALID_SESSION, END_OF_FILE, UNKNOWN_COMMAND, FILE_NOT_FOUND = 1, 4, 6, 7, 10

_NOT_FOUND = {LIST_DIRECTORY, OPEN_FILE_RO, REMOVE_FILE, REMOVE_DIRECTORY, CALC_FILE_CRC32}
_NO_SESSION = {READ_FILE, WRITE_FILE, BURST_READ_FILE}


def _no_files(_path: str) -> bytes | None:
    return None


class FtpServer:
    """One FTP session over read-only files: ``source(path)`` (the path as asked, with any
    ``?query``) gives a file or None."""

    def __init__(self, source: Callable[[str], bytes | None] = _no_files) -> None:
        self.source = source
        self.open: bytes | None = None  # the open file's snapshot
        self.session = 0

    def replies(self, request: bytes | list[int]) -> list[bytes]:
        """The reply payloads (251 bytes each) to a request payload; none for a reply
        (ACK/NAK) or a payload too short to carry a header."""
        raw = bytes(request)
        if len(raw) < _HEADER.size:
            return []
        seq, session, opcode, size, _req, _burst, _pad, offset = _HEADER.unpack_from(raw)
        data = raw[_HEADER.size : _HEADER.size + size]

        def answer(kind: int, body: bytes = b"", at: int = offset, burst: int = 0) -> bytes:
            next_seq = (seq + 1) & 0xFFFF
            header = _HEADER.pack(next_seq, session, kind, len(body), opcode, burst, 0, at)
            return (header + body).ljust(PAYLOAD_LEN, b"\0")

        if opcode in (ACK, NAK):
            return []
        if opcode in (TERMINATE_SESSION, RESET_SESSIONS):
            self.open = None
            return [answer(ACK)]
        if opcode == OPEN_FILE_RO:
            path = data.split(b"\0", 1)[0].decode(errors="replace")
            self.open = self.source(path)
            if self.open is None:
                return [answer(NAK, bytes([FILE_NOT_FOUND]))]
            self.session = session
            return [answer(ACK, struct.pack("<I", len(self.open)), at=0)]
        if opcode in (READ_FILE, BURST_READ_FILE):
            if self.open is None or session != self.session:
                return [answer(NAK, bytes([INVALID_SESSION]))]
            if offset >= len(self.open):
                return [answer(NAK, bytes([END_OF_FILE]))]
            chunk = max(1, min(size or MAX_DATA, MAX_DATA))
            if opcode == READ_FILE:
                return [answer(ACK, self.open[offset : offset + chunk])]
            starts = range(offset, len(self.open), chunk)[:BURST_CHUNKS]
            return [
                answer(ACK, self.open[at : at + chunk], at, int(at == starts[-1])) for at in starts
            ]
        if opcode in _NOT_FOUND:
            return [answer(NAK, bytes([FILE_NOT_FOUND]))]
        if opcode in _NO_SESSION:
            return [answer(NAK, bytes([INVALID_SESSION]))]
        return [answer(NAK, bytes([UNKNOWN_COMMAND]))]


def decode(payload: bytes | list[int]) -> tuple[int, int, int, int, bytes]:
    """(seq_number, opcode, req_opcode, size, data) of a payload, for tests and logs."""
    raw = bytes(payload)
    seq, _session, opcode, size, req, _b, _p, _off = _HEADER.unpack_from(raw)
    return seq, opcode, req, size, raw[_HEADER.size : _HEADER.size + size]
