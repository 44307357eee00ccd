"""What a long-running process keeps stays bounded, whatever it hears (issue 12 §4, soak)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pymavlink.dialects.v20 import common as mav

from companion.bus import codec
from companion.bus.codec import StateMsg
from companion.neighbours import MAX_REMEMBERED, NeighbourTable
from sim_bridge.cli import config_from_args
from sim_bridge.wiretap import WireTap


def _sim_args(**kw: object) -> argparse.Namespace:
    base: dict[str, object] = {
        k: None
        for k in (
            "config",
            "vehicles",
            "persona",
            "speed",
            "ready_after",
            "control_port",
            "tap_file",
        )
    }
    return argparse.Namespace(**{**base, **kw})  # fmt: skip


def test_the_sim_command_keeps_no_tap_records_in_memory(tmp_path: Path) -> None:
    assert config_from_args(_sim_args()).tap.capacity == 0
    f = tmp_path / "fleet.yaml"
    f.write_text("vehicles: 3\ntap: {capacity: 500000, file: out.jsonl}\n")
    cfg = config_from_args(_sim_args(config=str(f)))
    assert cfg.tap.capacity == 0 and cfg.tap.file == "out.jsonl" and cfg.vehicles == 3
    cfg = config_from_args(_sim_args(config=str(f), tap_file="other.jsonl"))
    assert cfg.tap.capacity == 0 and cfg.tap.file == "other.jsonl"
    assert not WireTap(cfg.tap.capacity).enabled


def test_a_tap_keeps_its_capacity_newest_first() -> None:
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    tap = WireTap(50)
    for i in range(1000):
        tap.record(i * 0.01, 0, "out", "api", enc.attitude_encode(i, 0, 0, 0, 0, 0, 0))
    kept = tap.records()
    assert len(kept) == 50 and kept[0].msg.time_boot_ms == 950


def _state(vehicle: int, flags: int) -> StateMsg:
    return StateMsg(vehicle, 7, 1, 0.0, (0.0, 0.0, -8.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, flags)


def test_a_flood_of_made_up_ids_leaves_the_neighbour_table_bounded() -> None:
    now = [0.0]
    table = NeighbourTable(own_id=0, stale_after=1.0, clock=lambda: now[0])
    assert table.admit(_state(1, codec.IN_RING)) is None  # a member, heard throughout
    for vid in range(2, 2 + 3 * MAX_REMEMBERED):  # each heard once, out of the ring
        now[0] += 0.01
        assert table.admit(_state(vid, 0)) is None
        table.admit(_state(1, codec.IN_RING)._replace(seq=int(now[0] * 100) + 1))
        table.fresh()
    assert MAX_REMEMBERED // 2 < table.remembered() <= MAX_REMEMBERED
    # The member fresh throughout keeps its boot: an earlier boot of it is still refused.
    assert table.admit(_state(1, codec.IN_RING)._replace(boot=6, seq=10**4)) == "old_boot"
