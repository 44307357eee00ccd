"""Outgoing signing timestamps follow the clock, so a receiver that starts late (a restarted
companion) still accepts a long-running sender's frames."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav

from sim_bridge.signing import VehicleSigning
from swarm_common.mavlink_signing import (
    NEW_STREAM_SLACK,
    datagram_parser,
    keep_current,
    new_signing,
    now_timestamp,
)

KEY = bytes(range(1, 33))
MINUTES_OF_FRAMES = 5 * NEW_STREAM_SLACK  # a sender's stamps fallen 5 min behind the clock


def _heartbeat() -> object:
    return mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 1, 0, 4, 3)


def _fresh_receiver_accepts(frame: bytes) -> bool:
    parser = datagram_parser(new_signing(KEY, link_id=0, sign_outgoing=False))
    msgs = parser.parse_buffer(bytearray(frame)) or []
    return [m.get_type() for m in msgs] == ["HEARTBEAT"]


def test_a_late_receiver_refuses_stamps_behind_the_clock_until_they_follow_it() -> None:
    sender = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    sender.signing = new_signing(KEY, link_id=0)
    sender.signing.timestamp -= MINUTES_OF_FRAMES  # pymavlink adds 1 a frame, not the clock
    assert not _fresh_receiver_accepts(bytes(_heartbeat().pack(sender)))  # taken for a replay
    keep_current(sender.signing)
    assert _fresh_receiver_accepts(bytes(_heartbeat().pack(sender)))
    before = sender.signing.timestamp
    keep_current(sender.signing)
    assert sender.signing.timestamp >= before  # never moved back


def test_the_simulators_frames_carry_the_clock_and_a_late_receiver_accepts_them() -> None:
    signing = VehicleSigning(KEY)
    state = signing.link("api")
    state.timestamp -= MINUTES_OF_FRAMES
    encoder = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = signing.pack(_heartbeat(), encoder, "api")
    stamp = int.from_bytes(frame[-12:-6], "little")
    assert stamp >= now_timestamp() - 100_000  # within a second of the clock
    assert _fresh_receiver_accepts(frame)
