"""Flights with the simulator's take-off drift and tracking noise on (issue 11 §5): real
companion processes over MAVLink and Zenoh never come closer than the safety distance in
any phase, climb included, and transit never stalls on a good ring."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_common.config import load_model
from swarm_tools.bench.realism_flights import fly, realism_config
from swarm_tools.fleet.config import FleetRunConfig
from tests.integration.ports import PortBlock
from tests.integration.test_fleet import _write

pytestmark = pytest.mark.integration

MAX_STALL_S = 5.0
TRACKING_NOISE = 0.3  # m/s: the top of what PX4 SIH was measured to show (0.1-0.3)


SEED = 1
"""One seeded flight: seeds 2 and 3 flew the same mission with other draws of the same
noise and asserted the same three things; the spread over seeds is the benchmark's
(``swarm_tools.bench.realism_flights``, 20 ten-vehicle flights)."""


def test_a_noisy_flight_keeps_its_distance_and_never_stalls_on_a_good_ring(
    tmp_path: Path, ports: PortBlock
) -> None:
    seed = SEED
    cfg_file = _write(tmp_path, ports, "peer", f"realism{seed}")
    base_cfg = load_model(str(cfg_file), FleetRunConfig)
    cfg = realism_config(base_cfg, seed, f"realism{seed}", tracking_noise=TRACKING_NOISE)
    row = fly(cfg, tmp_path / "run")
    assert row["success"] and row["arrived"], row
    assert row["closest_airborne_m"] >= cfg.companion.law.safety_distance, row
    assert row["transit_stall_good_ring_max_s"] <= MAX_STALL_S, row
