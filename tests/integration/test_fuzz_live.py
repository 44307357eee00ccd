"""Fuzzing a flying swarm (the short version of ``swarm_tools.bench.fuzz_live``).

Three companions fly over an unsigned simulator (so hostile frames reach its handlers)
while 12,000 hostile MAVLink frames hit every companion's and simulator's port and 10,000
malformed Zenoh payloads every key a companion reads: nothing crashes and nothing acts on
them. Loop-rate figures are the benchmark's; here only that every loop kept ticking. A hold
is a wrong action unless it answered data that really went missing (``fuzz_live.starved``:
the kernel dropped the vehicle's MAVLink datagrams, or its loop stalled); the logs of a run
with any hold are kept in ``out/test_fuzz_live/``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from swarm_tools.bench.flood import Ports
from swarm_tools.bench.fuzz_live import UNSIGNED_KINDS, run
from tests.integration.ports import PortBlock

pytestmark = pytest.mark.integration
KEEP = Path(__file__).resolve().parents[2] / "out" / "test_fuzz_live"


def test_hostile_frames_and_payloads_crash_nothing_and_move_nothing(
    tmp_path: Path, ports: PortBlock
) -> None:
    links = Ports(
        ports.api_local, ports.api_remote, ports.zenoh, gcs_local=ports.gcs_local,
        gcs_remote=ports.gcs_remote,
    )  # fmt: skip
    r = run(3, 12_000, 4_000.0, 10_000, 4_000.0, False, links, tmp_path, baseline=4.0,
            timeout=60.0)  # fmt: skip
    assert sum(r["mavlink"]["sent"].values()) == 12_000
    assert set(r["mavlink"]["sent"]) == set(UNSIGNED_KINDS)
    assert r["mavlink"]["per_port"] == {"companion": 4000, "sim_api": 4000, "sim_gcs": 4000}
    assert sum(r["zenoh"]["sent"].values()) == 10_000
    assert r["crashed"] == []
    assert all(c["ticks"] > 0 for c in r["fuzz"]["companions"])
    if r["wrong_actions"] or r["starved"]:
        shutil.copytree(tmp_path, KEEP, dirs_exist_ok=True)
    assert r["wrong_actions"] == [], (r["wrong_actions"], r["starved"], KEEP)
