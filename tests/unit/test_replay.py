"""Tlogs in pymavlink's format read back and merged in time order; replay over loopback UDP."""

from __future__ import annotations

import socket
import struct
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from swarm_tools.replay import COMPANION_COMPONENT, merged, play, read_tlog, tlog_files


def _tlog(path: Path, system: int, times: list[float], component: int = 1) -> None:
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    with path.open("wb") as f:
        for t in times:
            msg = mav.heartbeat_encode(2, 12, 129, 0, 4, 3)
            f.write(struct.pack(">Q", int(t * 1e6)) + msg.pack(mav))


def test_tlogs_merge_in_time_order_without_the_companions_own(tmp_path: Path) -> None:
    _tlog(tmp_path / "vehicle0.tlog", 1, [10.0, 10.5, 11.0])
    _tlog(tmp_path / "vehicle1.tlog", 2, [10.2, 10.7])
    _tlog(tmp_path / "companion.tlog", 1, [10.1], component=COMPANION_COMPONENT)
    paths = tlog_files(tmp_path)
    assert len(paths) == 3 and tlog_files(paths[0]) == [paths[0]]
    assert [f.t for f in read_tlog(tmp_path / "vehicle0.tlog")] == [10.0, 10.5, 11.0]
    frames = list(merged(paths))
    assert [f.t for f in frames] == [10.0, 10.2, 10.5, 10.7, 11.0]
    assert len(list(merged(paths, include_companion=True))) == 6


def test_play_sends_every_frame_to_the_port(tmp_path: Path) -> None:
    _tlog(tmp_path / "vehicle0.tlog", 1, [1.0, 1.01, 1.02])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(2.0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            n = play(
                merged([tmp_path / "vehicle0.tlog"]), lambda b: tx.sendto(b, rx.getsockname()), 0
            )
        got = [rx.recv(300) for _ in range(n)]
    mav = mavlink.MAVLink(None)
    assert n == 3 and all(mav.decode(bytearray(g)).get_type() == "HEARTBEAT" for g in got)
