"""`swarm cmd` as a real process: commands reach the companions, who acknowledge them."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.bus.security import ZenohSecurity
from companion.bus.vocabulary import encode_command
from companion.mission.states import Command
from swarm_tools.fleet.watcher import SwarmWatcher
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for
from tests.integration.test_companion_fleet import COMPANION, _states, launch, stop_all

pytestmark = pytest.mark.integration


def _cmd(*args: str, zport: int, keys: Path | None) -> subprocess.CompletedProcess[str]:
    """``swarm cmd`` as the operator (``keys``), or as a stranger with no certificate."""
    who = ["--keys", str(keys), "--vehicles", "2"] if keys else ["--insecure"]
    return subprocess.run(
        [sys.executable, "-m", "swarm_tools.cli", "cmd", *args, "--swarm", "optest",
         "--connect", f"tcp/127.0.0.1:{zport}", "--timeout", "5", *who],
        capture_output=True, text=True, timeout=30, check=False,
    )  # fmt: skip


def test_start_then_hold_one_vehicle(tmp_path: Path, ports: PortBlock) -> None:
    cfg_file = tmp_path / "companion.yaml"
    cfg_file.write_text(
        COMPANION.replace("swarm: itest", "swarm: optest").replace(
            "auto_start: true", "auto_start: false"
        )
    )
    fleet = fleet_config(
        ports,
        vehicles=2,
        persona="px4",
        homes={"layout": "grid", "spacing": 6},
        ports={"gcs_local": None},
    )
    with running(fleet) as ft, contextlib.ExitStack() as files:
        procs, logs = launch(2, ports, cfg_file, tmp_path, files)
        try:
            assert wait_for(lambda: _states(logs) == ["ready", "ready"], 30.0), _states(logs)
            keys = tmp_path / "keys"  # made by launch(): the companions fly secure
            stranger = _cmd("start", zport=ports.zenoh, keys=None)  # no certificate: not even heard
            assert stranger.returncode == 1 and "no vehicle alive" in stranger.stdout
            assert _states(logs) == ["ready", "ready"]
            started = _cmd("start", zport=ports.zenoh, keys=keys)
            assert started.returncode == 0, started.stdout + started.stderr
            assert "vehicle 0: acknowledged" in started.stdout
            assert "vehicle 1: acknowledged" in started.stdout
            assert wait_for(
                lambda: all(s in ("climb", "form", "transit") for s in _states(logs)), 20.0
            )
            held = _cmd("hold", "--vehicle", "1", zport=ports.zenoh, keys=keys)
            assert held.returncode == 0, held.stdout + held.stderr
            assert "vehicle 1: acknowledged" in held.stdout and "vehicle 0" not in held.stdout
            assert wait_for(lambda: _states(logs)[1] == "hold", 5.0)
            assert wait_for(lambda: ft.fleet.vehicles[1].autopilot.mode.value == "hold", 5.0)
            assert _states(logs)[0] != "hold"
            _expired_and_replayed_commands_are_refused(ports.zenoh, keys, logs)
        finally:
            stop_all(procs)


def _expired_and_replayed_commands_are_refused(zport: int, keys: Path, logs: list[Path]) -> None:
    """As the operator, over the secure bus: an expired hold and a replayed one move
    nothing (vehicle 0 flies on); a fresh one holds it; each refusal is counted."""
    sec = ZenohSecurity(mode="tls", keys=str(keys), roster=[0, 1])
    with SwarmWatcher("optest", [f"tcp/127.0.0.1:{zport}"], security=sec) as w:
        assert wait_for(lambda: 0 in w.statuses, 10.0)

        def rejects() -> dict[str, int]:
            return dict(w.statuses[0].rejects)

        put = w.session.put
        put(w.keys.cmd(0), encode_command(Command.HOLD, "old", time.time() - 60.0))
        assert wait_for(lambda: rejects().get("reject_command_expired", 0) == 1, 5.0), rejects()
        assert _states(logs)[0] != "hold"
        hold = encode_command(Command.HOLD, "h-once", time.time() + 10.0)
        put(w.keys.cmd(0), hold)
        assert wait_for(lambda: _states(logs)[0] == "hold", 5.0)
        w.send(Command.START, vehicle=0)  # resume
        assert wait_for(lambda: _states(logs)[0] in ("form", "transit"), 5.0)
        replays = rejects().get("reject_command_replayed", 0)  # a `swarm cmd` repeat is one too
        put(w.keys.cmd(0), hold)  # the same bytes again: a replay
        assert wait_for(lambda: rejects().get("reject_command_replayed", 0) == replays + 1, 5.0), (
            rejects()
        )
        assert _states(logs)[0] in ("form", "transit")
