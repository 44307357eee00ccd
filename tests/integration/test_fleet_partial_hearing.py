"""Partial hearing flown as a fleet (issue 15 §3): the demo's ten companions at Rc = R.

Each companion's law drops every neighbour farther than Rc (``law.comm_range``, as the
offline simulator's law does), so on the formed 20 m ring a vehicle hears only its two
nearest and the ring agrees on its slots through the slots relayed in the state message.
The fleet must still form, keep the safety distance and arrive. Opt-in
(``SWARM_PARTIAL_FLIGHT=1``): it took 75 s on the shared 2-core host (load ~13, 2026-12-16),
beyond the suite's 20 s budget for a new test.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest

from tests.integration.fleet_files import fleet_file
from tests.integration.ports import PortBlock
from tests.integration.processes import ours, swarm

pytestmark = pytest.mark.integration

RADIUS = 20.0  # the demo's ring
SAFETY = 3.0


@pytest.mark.skipif(
    not os.environ.get("SWARM_PARTIAL_FLIGHT"),
    reason="opt-in (SWARM_PARTIAL_FLIGHT=1): ten companions take about 75 s on the shared host",
)
@pytest.mark.timeout(240)
def test_the_demo_at_rc_equal_r_forms_keeps_separation_and_arrives(
    tmp_path: Path, ports: PortBlock, reap: list[Any]
) -> None:
    path = fleet_file(
        tmp_path,
        ports,
        "partial",
        vehicles=10,
        sim={"homes": {"layout": "random_box", "size": 30, "min_spacing": 4, "seed": 7}},
        companion={
            "law": {"radius": RADIUS, "comm_range": RADIUS, "v_max": 5, "safety_distance": SAFETY},
            "mission": {
                "path": {"kind": "line", "start": [15, 15], "end": [45, 15], "spacing": 15},
                "transit_speed": 3.0,
            },
            "safety": {"safety_distance": SAFETY},
        },
        thresholds={"formed_gap_cv": 0.02, "formed_radius_rms": 0.025, "dwell": 3},
    )
    out = tmp_path / "out"
    proc = swarm("fleet", "--config", str(path), "--out", str(out))
    reap.append(proc)
    try:
        output, _ = proc.communicate(timeout=200)
    except subprocess.TimeoutExpired as err:
        pytest.fail(f"the fleet ran out of time:\n{(err.output or b'').decode()[-3000:]}")
    text = output.decode(errors="replace")
    assert "all 10 vehicles arrived" in text, text[-3000:]
    meta = json.loads((out / "recording" / "meta.json").read_text())
    assert meta["comm_range_m"] == RADIUS
    m = json.loads((out / "report" / "metrics.json").read_text())
    assert m["formed"] and m["arrived"] and m["vehicles"] == 10, m
    assert m["min_separation_m"] >= SAFETY, m
    assert m["min_separation_formed_ratio"] > 0.8, m  # the ring's spacing kept once formed
    # Heard in part: the formed ring's Rc graph is far from complete (its λ2 would be 10;
    # nearest neighbours only give 2 − 2·cos(2π/10) ≈ 0.38), yet never partitioned.
    assert 0.0 < m["lambda2_formed"] < 5.0, m
    assert m["lambda2_min"] > 0.0, m
    assert ours(tmp_path) == []
