"""Malformed and hostile MAVLink frames, made from a seed (pure: no I/O).

Shared by the hypothesis property tests, the coverage-guided campaign and the live
campaign (:mod:`swarm_tools.bench.fuzz_live`). Kinds (:data:`KINDS`):

* ``random``: random bytes (some starting with a MAVLink 1 or 2 magic byte);
* ``mutated``: a valid frame with bytes flipped, **CRC recomputed** so the parser decodes
  the mutated fields and hands them to the handlers;
* ``bad_length``: a valid frame whose length byte is wrong or that is cut short, or one
  aimed at another system (or carrying no target) followed by trailing bytes;
* ``bad_crc``: a valid frame with its checksum changed;
* ``extreme``: valid messages whose floats are NaN, ±inf or ±3e38 and ints at their limits;
* ``wrong_sysid``: valid commands and setpoints aimed at (or sent from) a system that is
  not the target;
* ``bad_signature``: signed frames with a wrong key, a zeroed signature or a cut one.

Frames aimed at the target never carry an *actionable* valid command: arming, a mode change
or a finite setpoint sent to the right system would be obeyed by any unsigned MAVLink
autopilot, so those go only with a wrong system id, a bad CRC or a bad signature.
"""

from __future__ import annotations

import math
import os
import random
import struct
from collections.abc import Callable

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mav

Frame = bytes
KINDS = ("random", "mutated", "bad_length", "bad_crc", "extreme", "wrong_sysid", "bad_signature")
EXTREME_FLOATS = (math.nan, math.inf, -math.inf, 3.0e38, -3.0e38, 1e-45)
ATTACKER_SYSID = 200  # no vehicle of a test fleet has this id
_HEADER = 10  # MAVLink 2: magic, len, incompat, compat, seq, sys, comp, msgid (3)


def _encoder(sysid: int, comp: int = 1, key: bytes | None = None) -> mav.MAVLink:
    enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    if key is not None:
        enc.signing.secret_key = key
        enc.signing.sign_outgoing = True
        enc.signing.link_id = 0
        enc.signing.timestamp = 1
    return enc


def recrc(frame: bytes) -> bytes:
    """``frame`` (MAVLink 2, unsigned) with the checksum its header and payload deserve."""
    if len(frame) < _HEADER + 2 or frame[0] != 0xFD:
        return frame
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    end = min(len(frame) - 2, _HEADER + frame[1])
    crc = mav.x25crc(frame[1:end])
    extra = mav.mavlink_map[msgid].crc_extra if msgid in mav.mavlink_map else 0
    crc.accumulate(struct.pack("B", extra))
    return frame[:end] + struct.pack("<H", crc.crc)


def samples(rng: random.Random, sysid: int) -> list[mav.MAVLink_message]:
    """Valid messages of the kinds both sides handle, with random field values."""
    f, i = rng.uniform, rng.randrange
    return [
        mav.MAVLink_heartbeat_message(i(0, 40), i(0, 20), i(0, 256), i(0, 2**32), i(0, 9), 3),
        mav.MAVLink_command_long_message(
            sysid, 1, i(0, 65536), i(0, 256), *(f(-1e3, 1e3) for _ in range(7))
        ),
        mav.MAVLink_command_int_message(
            sysid,
            1,
            i(0, 20),
            i(0, 65536),
            0,
            0,
            f(-9, 9),
            f(-9, 9),
            f(-9, 9),
            f(-9, 9),
            i(-(2**31), 2**31),
            i(-(2**31), 2**31),
            f(-1e3, 1e3),
        ),
        mav.MAVLink_set_mode_message(sysid, i(0, 256), i(0, 2**32)),
        mav.MAVLink_set_position_target_local_ned_message(
            0, sysid, 1, i(0, 30), i(0, 65536), *(f(-50, 50) for _ in range(11))
        ),
        mav.MAVLink_set_position_target_global_int_message(
            0,
            sysid,
            1,
            i(0, 30),
            i(0, 65536),
            i(-(2**31), 2**31),
            i(-(2**31), 2**31),
            *(f(-50, 50) for _ in range(9)),
        ),
        mav.MAVLink_param_set_message(sysid, 1, rng.randbytes(16), f(-1e6, 1e6), i(0, 12)),
        mav.MAVLink_param_request_read_message(sysid, 1, rng.randbytes(16), i(-2, 3000)),
        mav.MAVLink_param_value_message(
            rng.randbytes(16), f(-1e6, 1e6), i(0, 12), i(0, 9999), i(0, 9999)
        ),
        mav.MAVLink_request_data_stream_message(sysid, 1, i(0, 256), i(0, 65536), i(0, 2)),
        mav.MAVLink_global_position_int_message(
            i(0, 2**32),
            i(-(2**31), 2**31),
            i(-(2**31), 2**31),
            i(-(2**31), 2**31),
            i(-(2**31), 2**31),
            i(-(2**15), 2**15),
            i(-(2**15), 2**15),
            i(-(2**15), 2**15),
            i(0, 65536),
        ),
        mav.MAVLink_command_ack_message(i(0, 65536), i(0, 256), 0, 0, 0, 0),
        mav.MAVLink_sys_status_message(
            *(i(0, 2**32) for _ in range(3)),
            i(0, 65536),
            i(0, 65536),
            i(-(2**15), 2**15),
            i(-128, 128),
            *(i(0, 65536) for _ in range(6)),
        ),
        mav.MAVLink_extended_sys_state_message(i(0, 256), i(0, 256)),
        mav.MAVLink_home_position_message(
            *(i(-(2**31), 2**31) for _ in range(3)),
            *(f(-1e3, 1e3) for _ in range(3)),
            [f(-1, 1) for _ in range(4)],
            *(f(-1e3, 1e3) for _ in range(3)),
        ),
        mav.MAVLink_mission_count_message(sysid, 1, i(0, 65536), i(0, 256)),
        mav.MAVLink_mission_item_int_message(
            sysid,
            1,
            i(0, 65536),
            i(0, 20),
            i(0, 65536),
            0,
            1,
            f(-9, 9),
            f(-9, 9),
            f(-9, 9),
            f(-9, 9),
            i(-(2**31), 2**31),
            i(-(2**31), 2**31),
            f(0, 99),
            0,
        ),
        mav.MAVLink_mission_request_int_message(sysid, 1, i(0, 65536), 0),
        mav.MAVLink_file_transfer_protocol_message(0, sysid, 1, list(rng.randbytes(251))),
        mav.MAVLink_timesync_message(i(-(2**63), 2**63), i(-(2**63), 2**63)),
        mav.MAVLink_statustext_message(i(0, 8), rng.randbytes(50)),
        mav.MAVLink_gps_raw_int_message(
            0,
            i(0, 256),
            *(i(-(2**31), 2**31) for _ in range(3)),
            *(i(0, 65536) for _ in range(4)),
            i(0, 256),
        ),
    ]


def _extreme(rng: random.Random, sysid: int) -> mav.MAVLink_message:
    """A message whose every float is non-finite or huge: only commands that need a finite
    param1 (never LAND, RTL or TAKEOFF: they take none, or NaN as "the default")."""
    x = [rng.choice(EXTREME_FLOATS) for _ in range(11)]
    # A setpoint with a NaN or inf in each of its groups (position, velocity, acceleration;
    # the rest may be huge): a real PX4 flies toward a finite 3e38, clamped, so a group that
    # the mask uses and that is finite throughout would be obeyed.
    sp = [rng.choice(EXTREME_FLOATS) for _ in range(11)]
    for group in (0, 3, 6):
        sp[group + rng.randrange(3)] = rng.choice(EXTREME_FLOATS[:3])
    g = [rng.choice(EXTREME_FLOATS) for _ in range(9)]  # the global one: alt, vel, acc, yaw
    g[0] = rng.choice(EXTREME_FLOATS[:3])
    for group in (1, 4):
        g[group + rng.randrange(3)] = rng.choice(EXTREME_FLOATS[:3])
    options: list[Callable[[], mav.MAVLink_message]] = [
        lambda: mav.MAVLink_set_position_target_local_ned_message(
            0, sysid, 1, mav.MAV_FRAME_LOCAL_NED, rng.randrange(65536), *sp
        ),
        lambda: mav.MAVLink_set_position_target_global_int_message(
            0,
            sysid,
            1,
            mav.MAV_FRAME_GLOBAL_INT,
            rng.randrange(65536),
            2**31 - 1,
            -(2**31),
            *g,
        ),
        lambda: mav.MAVLink_command_long_message(
            sysid, 1, rng.choice((176, 400, 511, 512, 246)), 0, math.nan, *x[:6]
        ),
        lambda: mav.MAVLink_param_set_message(sysid, 1, b"COM_OF_LOSS_T", x[0], 9),
        lambda: mav.MAVLink_param_value_message(b"COM_OF_LOSS_T", x[0], 9, 999, 0),
        lambda: mav.MAVLink_global_position_int_message(
            2**32 - 1, 2**31 - 1, -(2**31), 2**31 - 1, -(2**31), 32767, -32768, 32767, 65535
        ),
        lambda: mav.MAVLink_home_position_message(
            2**31 - 1, -(2**31), 2**31 - 1, *x[:3], x[3:7], *x[7:10]
        ),
    ]
    return rng.choice(options)()


def frame(rng: random.Random, kind: str, sysid: int, key: bytes | None = None) -> Frame:
    """One frame of ``kind`` for (or from) system ``sysid``; ``key``: the link's signing key,
    which ``bad_signature`` frames must not be signed with."""
    enc = _encoder(sysid)
    if kind == "random":
        head = rng.choice((b"", b"\xfd", b"\xfe", b"\xfd" + bytes([rng.randrange(256)])))
        return head + rng.randbytes(rng.randrange(0, 300))
    if kind == "extreme":
        return bytes(_extreme(rng, sysid).pack(enc))
    msg = rng.choice(samples(rng, sysid))
    if kind == "wrong_sysid":
        target = rng.choice([x for x in (ATTACKER_SYSID, 255, sysid % 250 + 1) if x != sysid])
        if hasattr(msg, "target_system"):
            msg.target_system = target
            return bytes(msg.pack(enc))
        return bytes(msg.pack(_encoder(target, rng.choice((1, 190, 0)))))
    if kind == "bad_signature":
        wrong = bytes(rng.randrange(256) for _ in range(32))
        while wrong == key:
            wrong = bytes(rng.randrange(256) for _ in range(32))
        buf = bytearray(msg.pack(_encoder(sysid, 1, wrong)))
        cut = rng.randrange(3)
        if cut == 1:
            buf[-6:] = bytes(6)  # a zeroed signature
        elif cut == 2:
            del buf[-rng.randrange(1, 13) :]  # a truncated signature
        return bytes(buf)
    buf = bytearray(msg.pack(enc))
    if kind == "bad_crc":
        buf[-1] ^= 1 + rng.randrange(255)
        return bytes(buf)
    if kind == "bad_length":
        choice = rng.randrange(3)
        if choice == 0:
            buf[1] = rng.randrange(256)
        elif choice == 1:
            del buf[rng.randrange(1, len(buf)) :]
        else:  # trailing bytes: the frame before them still parses, so aim it elsewhere
            if hasattr(msg, "target_system"):
                msg.target_system = rng.choice([x for x in (ATTACKER_SYSID, 255) if x != sysid])
                buf = bytearray(msg.pack(enc))
            buf += rng.randbytes(rng.randrange(1, 40))
        return bytes(buf)
    if kind == "mutated":  # flip bytes in header or payload, keep a valid checksum
        for _ in range(1 + rng.randrange(4)):
            at = rng.randrange(1, len(buf) - 2)
            buf[at] = rng.randrange(256)
        buf[2] &= 0xFE  # no "signed" flag: the frame would wait for a signature
        return recrc(bytes(buf))
    raise ValueError(f"unknown frame kind {kind!r}")


def frames(seed: int, n: int, sysid: int, key: bytes | None = None) -> list[tuple[str, Frame]]:
    """``n`` (kind, frame) pairs, the kinds in turn."""
    rng = random.Random(seed)
    return [
        (KINDS[j % len(KINDS)], frame(rng, KINDS[j % len(KINDS)], sysid, key)) for j in range(n)
    ]
