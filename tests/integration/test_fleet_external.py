"""`swarm fleet` with external autopilots (a `swarm sim` started by the test, as SITL or real
autopilots would be), recorded beside it by `swarm record`."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.integration import ux_checks
from tests.integration.fleet_files import DROP, fleet_file
from tests.integration.ports import PortBlock
from tests.integration.processes import stop
from tests.integration.sim_helpers import wait_for

pytestmark = pytest.mark.integration

SIM = """
vehicles: 2
persona: px4
homes: {{layout: grid, spacing: 6}}
ready_after: 1
tap: {{capacity: 0}}
ports: {{api_local: {api_local}, api_remote: {api_remote}, gcs_local: null}}
"""

SWARM = [sys.executable, "-m", "swarm_tools.cli"]


def test_fleet_flies_external_autopilots_and_swarm_record_records_it(
    tmp_path: Path, ports: PortBlock
) -> None:
    sim_cfg = tmp_path / "sim.yaml"
    sim_cfg.write_text(SIM.format(api_local=ports.api_local, api_remote=ports.api_remote))
    fleet_cfg = fleet_file(
        tmp_path,
        ports,
        "external",
        vehicles=2,
        sim=DROP,
        autopilots="external",
        urls=[f"udpin:127.0.0.1:{ports.api_remote + i}" for i in range(2)],
        system_ids=[1, 2],
        mavlink_signing=False,
        companion={
            "swarm": "extern",
            "law": {"radius": 6},
            "mission": {"path": {"end": [18, 3], "spacing": 5}, "transit_speed": 3.0},
        },
        thresholds={"formed_gap_cv": 0.03, "formed_radius_rms": 0.05, "dwell": 2},
    )
    out, rec = tmp_path / "out", tmp_path / "rec"
    with open(tmp_path / "sim.log", "wb") as sim_log:
        sim = subprocess.Popen([*SWARM, "sim", "--config", str(sim_cfg)], stdout=sim_log,
                               stderr=subprocess.STDOUT)  # fmt: skip
    fleet = subprocess.Popen([*SWARM, "fleet", "--config", str(fleet_cfg), "--out", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT)  # fmt: skip
    record: subprocess.Popen[bytes] | None = None
    try:
        states = out / "recording" / "states.csv"
        assert wait_for(lambda: states.exists() and ",climb" in states.read_text(), 90.0)
        record = subprocess.Popen(
            [*SWARM, "record", "--config", str(fleet_cfg), "--out", str(rec), "--rate", "5"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        )  # fmt: skip
        output, _ = fleet.communicate(timeout=150)
        text = output.decode(errors="replace")
        assert fleet.returncode == 0, text[-3000:]
        assert "2 external autopilots" in text and "all 2 vehicles arrived" in text, text
        # The autopilots were not the launcher's: it started no simulator and stopped none.
        assert sim.poll() is None, (tmp_path / "sim.log").read_text()[-2000:]
        assert not (out / "logs" / "sim.log").exists()
        assert not (out / "configs" / "sim.yaml").exists()
        for i in range(2):
            comp = yaml.safe_load((out / "configs" / f"companion{i}.yaml").read_text())
            ap = comp["autopilot"]
            assert (ap["url"], ap["system_id"]) == (
                f"udpin:127.0.0.1:{ports.api_remote + i}",
                i + 1,
            )
        m = json.loads((out / "report" / "metrics.json").read_text())
        assert m["formed"] and m["arrived"] and m["vehicles"] == 2
        ux_checks.check_tlogs(out / "tlogs", 2)
        record.send_signal(signal.SIGINT)
        rec_out, _ = record.communicate(timeout=30)
        assert record.returncode == 0, rec_out.decode(errors="replace")
    finally:
        for proc in (fleet, record):
            if proc is not None:
                stop(proc)
        stop(sim, signal.SIGINT)
    # `swarm record`'s folder is a recording like the fleet's, with both vehicles flying.
    got = np.genfromtxt(rec / "states.csv", delimiter=",", names=True, dtype=None,
                        encoding="utf-8")  # fmt: skip
    assert set(np.unique(got["vehicle"])) == {0, 1}
    assert {"transit", "arrived"} <= set(np.unique(got["state"]))
    meta = json.loads((rec / "meta.json").read_text())
    assert meta["swarm"] == "extern" and meta["vehicles"] == 2 and "ended_t" in meta
    assert sim.returncode == 0
