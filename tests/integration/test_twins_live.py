"""Two companion processes configured as one vehicle id (a copy-paste error), on real
processes: both say so, neither flies the ring, and the third companion flies on."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for
from tests.integration.test_companion_fleet import COMPANION, _states, stop_all

pytestmark = pytest.mark.integration

IDS = (0, 1, 1)  # the third companion flies autopilot 2 but was given vehicle id 1


def test_two_companions_under_one_id_say_so_and_neither_flies_the_ring(
    tmp_path: Path, ports: PortBlock
) -> None:
    cfg_file = tmp_path / "companion.yaml"
    cfg_file.write_text(COMPANION.replace("swarm: itest", "swarm: twintest"))
    fleet = fleet_config(ports, vehicles=3, persona="px4", homes={"layout": "grid", "spacing": 6},
                         ports={"gcs_local": None})  # fmt: skip
    logs = [tmp_path / f"tick{k}.jsonl" for k in range(3)]
    errs = [tmp_path / f"c{k}.log" for k in range(3)]
    with running(fleet), contextlib.ExitStack() as stack:
        procs: list[subprocess.Popen[bytes]] = []
        stack.callback(lambda: stop_all(procs))  # also those started before a failing one
        for k, vid in enumerate(IDS):
            args = [sys.executable, "-m", "swarm_tools.cli", "companion", "--config",
                    str(cfg_file), "--vehicle-id", str(vid), "--system-id", str(k + 1),
                    "--mavlink", f"udpin:127.0.0.1:{ports.api_remote + k}",
                    "--zenoh-listen", f"tcp/127.0.0.1:{ports.zenoh + k}",
                    "--tick-log", str(logs[k])]  # fmt: skip
            for j in range(3):
                if j != k:
                    args += ["--zenoh-connect", f"tcp/127.0.0.1:{ports.zenoh + j}"]
            err = stack.enter_context(open(errs[k], "wb"))
            procs.append(subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=err))
        assert wait_for(lambda: _states(logs)[0] in ("form", "transit"), 90.0), _states(logs)
        said = "another companion flies under our id"
        assert wait_for(lambda: all(said in errs[k].read_text() for k in (1, 2)), 10.0)
        assert said not in errs[0].read_text()
        for log in logs[1:]:  # neither flew the ring (in the one slot): on the ground
            states = {json.loads(line)["state"] for line in log.read_text().splitlines()[:-1]}
            assert not states & {"form", "transit", "arrived"}, states
