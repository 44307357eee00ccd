"""MAVLink 2 signing, shared by the companion and the simulator (pymavlink's own machinery).

* :func:`read_key`: a 32-byte key from a hex file that only its owner may read.
* :func:`new_signing`: pymavlink's per-link signing state, signing outgoing frames.
* :func:`datagram_parser`: a parser for one datagram that verifies with a given state;
  :func:`parse_datagram` parses each next datagram with it as a fresh one would.
* :func:`check_signature`: pymavlink's check, with the order fixed: pymavlink records a
  stream's timestamp *before* comparing the signature, so one forged frame with a timestamp
  far ahead would make every genuine frame of that (link, system, component) "old" for good.
  Here the timestamp counts only once the signature matched, and our own stamps move past
  every one accepted.
"""

from __future__ import annotations

import hashlib
import hmac
import stat
import struct
import time
from functools import partial
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

KEY_BYTES = 32
SIGNED_FLAG = 0x01  # MAVLINK_IFLAG_SIGNED in incompat_flags
NEW_STREAM_SLACK = 6_000_000  # 60 s in 10 µs units: how far behind a new stream may start
EPOCH_2015 = 1420070400
_MAX_KEY_FILE = 256


class SigningKeyError(ValueError):
    """A signing key file that cannot be used; the message names the file and why."""


def read_key(path: str) -> bytes:
    """The key in ``path``: 64 hex digits (whitespace around them allowed), in a file with
    no group or other permissions. Raises ValueError with the file and what is wrong."""
    p = Path(path)
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):
            raise SigningKeyError(f"signing key {path}: not a regular file")
        if st.st_mode & 0o077:
            raise SigningKeyError(
                f"signing key {path}: mode {stat.S_IMODE(st.st_mode):04o} lets others read it; "
                f"0600 expected (chmod 600 {path})"
            )
        with p.open("rb") as f:
            raw = f.read(_MAX_KEY_FILE + 1)
    except OSError as err:
        raise SigningKeyError(f"signing key {path}: cannot be read ({err.strerror})") from None
    if len(raw) > _MAX_KEY_FILE:
        raise SigningKeyError(f"signing key {path}: too long for {KEY_BYTES} bytes in hex")
    try:
        key = bytes.fromhex(raw.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        raise SigningKeyError(f"signing key {path}: not hexadecimal") from None
    if len(key) != KEY_BYTES:
        raise SigningKeyError(f"signing key {path}: {len(key)} bytes, {KEY_BYTES} expected")
    if not any(key):
        raise SigningKeyError(f"signing key {path}: all zero (a zero key means signing is off)")
    return key


def now_timestamp(wall: float | None = None) -> int:
    """MAVLink's signing clock: 10 µs units since 2015-01-01 UTC (of ``wall``, UNIX s;
    default the system's clock)."""
    return int(max((time.time() if wall is None else wall) - EPOCH_2015, 0.0) * 100_000)


def keep_current(signing: Any, now: int | None = None) -> None:
    """Move an outgoing signing timestamp up to the clock (never back). pymavlink only adds 1
    per frame, so a sender's stamps fall behind real time by about a second a second; a
    receiver that starts a new stream (a restarted companion) then takes every frame for a
    replay from more than ``NEW_STREAM_SLACK`` ago and refuses it, for good. MAVLink's
    signing timestamps are meant to follow the clock."""
    signing.timestamp = max(signing.timestamp, now_timestamp() if now is None else now)


def new_signing(key: bytes | None, link_id: int, sign_outgoing: bool = True) -> Any:
    """A pymavlink ``MAVLinkSigning`` for one link (``key`` None: signing off)."""
    s = mav.MAVLinkSigning()
    s.secret_key = key
    s.link_id = link_id & 0xFF
    s.sign_outgoing = key is not None and sign_outgoing
    s.timestamp = now_timestamp()
    return s


def check_signature(
    parser: Any, msgbuf: bytes | bytearray, src_system: int, src_component: int
) -> bool:
    """Signature first, then the stream's timestamp (see the module's docstring)."""
    signing = parser.signing
    digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
        return False
    tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    timestamp = tlow + (thigh << 32)
    stream = (msgbuf[-13], src_system, src_component)
    last = signing.stream_timestamps.get(stream)
    if last is not None:
        if timestamp <= last:
            return False  # a replay, or out of order
    elif timestamp + NEW_STREAM_SLACK < signing.timestamp:
        return False  # a new stream from long ago: a replay
    signing.stream_timestamps[stream] = timestamp
    # Past it, not onto it: a peer that restarted with its clock behind lifts its stamps to
    # ours from our frames, and ours may echo the last it sent us (pymavlink signs, then adds
    # 1): its next frame would repeat that stamp and be refused.
    signing.timestamp = max(signing.timestamp, timestamp + 1)
    return True


def datagram_parser(signing: Any, src_system: int = 0, src_component: int = 0) -> Any:
    """A robust parser for one datagram (a datagram is a unit: nothing carries over), which
    verifies with ``signing`` (shared, so replay protection spans datagrams)."""
    parser = mav.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    parser.robust_parsing = True
    install(parser, signing)
    return parser


def parse_datagram(parser: Any, data: bytes) -> list[Any]:
    """The messages of one datagram, parsed with a parser from :func:`datagram_parser` that
    is used again for every datagram (making one costs more than parsing a frame): what an
    earlier datagram left in it (a truncated frame, a bad prefix) is dropped first, so
    nothing carries over, as with a fresh parser (tests/unit/test_mavlink_trust.py).
    Raises what pymavlink raises for a frame it cannot even classify."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mav.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False
    # pymavlink's parse_buffer, without its last call, which finds the buffer empty (the
    # datagram held whole frames, the common case) and returns nothing.
    out = []
    msg = parser.parse_char(data)
    while msg is not None:
        out.append(msg)
        if parser.buf_len() == 0:
            break
        msg = parser.parse_char(b"")
    return out


def install(parser: Any, signing: Any) -> None:
    """Make ``parser`` verify with ``signing`` and the fixed check."""
    parser.signing = signing
    parser.check_signature = partial(check_signature, parser)


def carried_signature(msg: Any) -> bool:
    """Whether a decoded message, or a BAD_DATA frame, had the signed flag set."""
    if msg.get_type() == "BAD_DATA":
        data = bytes(msg.data)
        return len(data) > 2 and data[0] == mav.PROTOCOL_MARKER_V2 and bool(data[2] & SIGNED_FLAG)
    header = getattr(msg, "_header", None)
    return bool(header is not None and header.incompat_flags & SIGNED_FLAG)


def refused_signature(msg: Any) -> bool:
    """A BAD_DATA that pymavlink made of a frame refused for its signature."""
    return msg.get_type() == "BAD_DATA" and "signature" in str(getattr(msg, "reason", ""))
