"""The launcher's fault handling without a flight: restart policy, back-off, giving up,
busy ports, early exits with their log, the report's Faults section, the systemd unit."""

from __future__ import annotations

import configparser
import json
import math
import os
import socket
import sys
import time
from pathlib import Path

import pytest
from pydantic import ValidationError

from swarm_tools.fleet.config import FleetRunConfig, RestartPolicy
from swarm_tools.fleet.flight import Flight, FlightResult, ended_early
from swarm_tools.fleet.ports import PortBusyError, bind_error, check_free
from swarm_tools.fleet.processes import Processes
from swarm_tools.fleet.recording import load
from swarm_tools.fleet.report import faults, summary
from swarm_tools.fleet.supervisor import Supervisor, describe_exit

UNIT = Path(__file__).parents[2] / "config" / "systemd" / "swarm-companion@.service"


@pytest.mark.parametrize(
    "bad",
    [
        {"delay": math.nan},
        {"window": math.inf},
        {"max": -1},
        {"max": 1000},
        {"window": 0},
        {"delay": 5, "max_delay": 2},
        {"policy": "sometimes"},
        {"retries": 3},
    ],
)
def test_a_bad_restart_policy_is_refused(bad: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        RestartPolicy.model_validate(bad)
    with pytest.raises(ValidationError):
        FleetRunConfig.model_validate({"restart": bad})


def test_back_off_doubles_up_to_the_cap_then_gives_up() -> None:
    sup = Supervisor(RestartPolicy(max=5, window=60, delay=1, max_delay=4))
    now, delays = 0.0, []
    for _ in range(5):
        (died,) = sup.ended(1, -9, now)
        assert died.kind == "died" and "SIGKILL" in died.detail
        due_at = min(t for t in sup._due.values())
        delays.append(due_at - now)
        assert sup.due(due_at - 0.01) == [] and sup.pending(1)
        assert sup.due(due_at) == [1] and not sup.pending(1)
        assert sup.restarted(1, due_at).kind == "restarted"
        now = due_at + 0.5
    assert delays == [1, 2, 4, 4, 4]
    events = sup.ended(1, 1, now)
    assert [e.kind for e in events] == ["died", "gave_up"]
    assert "5 restarts within 60 s" in events[1].detail
    assert sup.gave_up == {1} and sup.handled(1) and sup.due(now + 100) == []


def test_restarts_older_than_the_window_no_longer_count() -> None:
    sup = Supervisor(RestartPolicy(max=1, window=10, delay=1))
    sup.ended(0, 1, 0.0)
    assert sup.due(1.0) == [0]
    sup.restarted(0, 1.0)
    assert [e.kind for e in sup.ended(0, 1, 5.0)] == ["died", "gave_up"]
    later = Supervisor(RestartPolicy(max=1, window=10, delay=1))
    later.ended(0, 1, 0.0)
    later.due(1.0)
    later.restarted(0, 1.0)
    (died,) = later.ended(0, 1, 20.0)  # the one restart is 19 s old: the delay starts over
    assert died.kind == "died" and "restart in 1 s" in died.detail


@pytest.mark.parametrize(
    ("policy", "code", "restarts"),
    [("on-failure", 0, False), ("on-failure", 2, True), ("on-failure", -15, True),
     ("no", -9, False), ("always", 0, True)],
)  # fmt: skip
def test_the_policy_decides_which_exits_restart(policy: str, code: int, restarts: bool) -> None:
    sup = Supervisor(RestartPolicy.model_validate({"policy": policy}))
    kinds = [e.kind for e in sup.ended(3, code, 0.0)]
    assert kinds == (["died"] if restarts else ["died", "gave_up"])


def test_exit_descriptions() -> None:
    assert describe_exit(0) == "exit code 0"
    assert describe_exit(2) == "exit code 2"
    assert describe_exit(-9) == "killed by SIGKILL (-9)"


def test_every_assigned_port_is_listed() -> None:
    peer = FleetRunConfig.model_validate(
        {"vehicles": 3, "sim": {"ports": {"gcs_local": None}}, "zenoh": {"base_port": 9000}}
    )
    ports = peer.bound_ports()
    assert ("tcp", "127.0.0.1", 9003, "companion2 Zenoh listen") in ports
    assert ("udp", "127.0.0.1", 14542, "companion2 MAVLink") in ports
    assert ("udp", "127.0.0.1", 14580, "simulator, vehicle 0 API link") in ports
    assert len(ports) == 9
    router = FleetRunConfig.model_validate({"vehicles": 2, "zenoh": {"topology": "router"}})
    assert sum(1 for p in router.bound_ports() if p[0] == "tcp") == 1
    assert len(router.bound_ports()) == 1 + 2 * 3  # API and GCS per vehicle, companion each


def test_a_busy_port_is_named_and_a_free_one_passes() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp, socket.socket() as tcp:
        udp.bind(("127.0.0.1", 0))
        tcp.bind(("127.0.0.1", 0))
        tcp.listen()
        u, t = udp.getsockname()[1], tcp.getsockname()[1]
        assert bind_error("udp", "127.0.0.1", u) is not None
        assert bind_error("tcp", "127.0.0.1", t) is not None
        with pytest.raises(PortBusyError, match=rf"udp port 127.0.0.1:{u} \(sim\)"):
            check_free([("udp", "127.0.0.1", u, "sim")])
        with pytest.raises(PortBusyError, match=rf"tcp port 127.0.0.1:{t} \(zenoh\)"):
            check_free([("tcp", "127.0.0.1", t, "zenoh")])
    check_free([("udp", "127.0.0.1", u, "sim"), ("tcp", "127.0.0.1", t, "zenoh")])
    with pytest.raises(PortBusyError, match="assigned twice: a and b"):
        check_free([("udp", "127.0.0.1", u, "a"), ("udp", "127.0.0.1", u, "b")])


def _python(tmp_path: Path) -> Processes:
    return Processes(tmp_path / "logs", command=[sys.executable, "-c"])


def _wait_ended(procs: Processes, name: str) -> None:
    procs.children[name].wait(10)


def _ours_if_a_child_can_be_nicer_by(step: int) -> int:
    """This process's niceness; the test is skipped if a child cannot be ``step`` nicer."""
    ours = os.nice(0)
    if ours > 19 - step:
        pytest.skip(f"this test runs at niceness {ours}: a child cannot be {step} nicer")
    return ours


def test_a_child_started_nicer_stays_so_when_restarted(tmp_path: Path) -> None:
    ours = _ours_if_a_child_can_be_nicer_by(5)
    procs = _python(tmp_path)
    script = "import os; print('nice', os.nice(0))"
    procs.start("companion0", [script], nice=5)
    _wait_ended(procs, "companion0")
    procs.restart("companion0")
    _wait_ended(procs, "companion0")
    assert procs.log("companion0").read_text().count(f"nice {ours + 5}") == 2


@pytest.mark.skipif(not Path("/proc/self/autogroup").exists(), reason="no autogroup scheduling")
def test_a_nicer_child_in_its_own_session_has_its_scheduling_group_as_nice(tmp_path: Path) -> None:
    """A child is a session of its own, hence (autogroup) a scheduling group of its own:
    the group must be as nice as the process, or nice ranks nothing against the simulator."""
    ours = _ours_if_a_child_can_be_nicer_by(5)
    procs = _python(tmp_path)
    script = "print(open('/proc/self/autogroup').read())"
    procs.start("companion0", [script], nice=5)
    procs.start("sim", [script])
    _wait_ended(procs, "companion0"), _wait_ended(procs, "sim")
    assert f"nice {ours + 5}" in procs.log("companion0").read_text()
    assert f"nice {ours}" in procs.log("sim").read_text()


def test_a_child_ending_during_start_up_stops_the_flight_with_its_log(tmp_path: Path) -> None:
    flight = Flight(FleetRunConfig(vehicles=2), tmp_path, lambda *_: None)
    flight.procs = _python(tmp_path)
    script = "import sys; print('one'); print('bind failed'); sys.exit(3)"
    flight.procs.start("companion1", [script])
    _wait_ended(flight.procs, "companion1")
    reason = flight.check_children("ready", time.monotonic(), None)
    assert reason is not None
    assert "companion1 ended during start-up (exit code 3)" in reason
    assert reason.rstrip().endswith("bind failed") and "companion1.log" in reason
    assert ended_early(flight.procs, "companion1", 3, "x") == reason.replace("during start-up", "x")


def test_in_flight_a_companion_is_restarted_then_given_up_on(tmp_path: Path) -> None:
    cfg = FleetRunConfig.model_validate({"restart": {"max": 2, "delay": 0, "max_delay": 0}})
    said: list[str] = []
    flight = Flight(cfg, tmp_path, lambda *_: None, said.append)
    flight.procs = _python(tmp_path)
    flight.procs.start("companion0", ["import sys; print('crash'); sys.exit(1)"])
    for _ in range(3):
        _wait_ended(flight.procs, "companion0")
        assert flight.check_children("flying", time.monotonic(), None) is None
    kinds = [f.kind for f in flight.faults]
    assert kinds == ["died", "restarted", "died", "restarted", "died", "gave_up"]
    assert flight.supervisor.gave_up == {0}
    assert any("companion0 gave up" in line for line in said)
    log = (tmp_path / "logs" / "companion0.log").read_text()
    assert log.count("crash") == 3 and log.count("started again") == 2
    # The simulator ending in flight is fatal, whatever the policy.
    flight.procs.start("sim", ["raise SystemExit(1)"])
    _wait_ended(flight.procs, "sim")
    reason = flight.check_children("flying", time.monotonic(), None)
    assert reason is not None and reason.startswith("sim ended in flight")


def test_the_report_lists_the_faults(tmp_path: Path) -> None:
    (tmp_path / "meta.json").write_text(json.dumps({"swarm": "s"}))
    (tmp_path / "states.csv").write_text("t,vehicle\n0.0,0\n")
    (tmp_path / "events.csv").write_text(
        "t,vehicle,state,reason\n1.0,1,form,\n5.5,1,died,killed by SIGKILL (-9); restart in 1 s\n"
        "6.5,1,restarted,restart 1 of at most 5 within 60 s\n"
    )
    found = faults(load(tmp_path))
    assert [(f["vehicle"], f["kind"]) for f in found] == [(1, "died"), (1, "restarted")]
    assert "SIGKILL" in found[0]["detail"]
    (tmp_path / "events.csv").write_text("t,vehicle,state,reason\n1.0,1,form,x\n")
    assert faults(load(tmp_path)) == []


def test_the_report_markdown_has_a_faults_section() -> None:
    from swarm_tools.fleet import report

    lines = report._faults_section([{"t": 5.5, "vehicle": 1, "kind": "died", "detail": "x"}])
    assert lines[0] == "## Faults" and "| 5.5 | 1 | died | x |" in lines
    assert "None" in report._faults_section([])[2]
    assert callable(summary)


def test_the_systemd_unit_matches_the_launchers_policy() -> None:
    unit = configparser.ConfigParser(interpolation=None, strict=True)
    unit.optionxform = str  # type: ignore[assignment,method-assign]
    unit.read_string(UNIT.read_text())
    svc, u = unit["Service"], unit["Unit"]
    policy = RestartPolicy()
    assert svc["Restart"] == policy.policy == "on-failure"
    assert float(svc["RestartSec"]) == policy.delay
    assert float(svc["RestartMaxDelaySec"]) == policy.max_delay
    assert float(u["StartLimitIntervalSec"]) == policy.window
    assert int(u["StartLimitBurst"]) == policy.max + 1  # systemd counts the first start too
    assert svc["ExecStart"] == (
        "/usr/bin/env swarm companion --config /etc/swarm/companion.yaml --vehicle-id %i"
    )
    assert svc["User"] == "swarm" and svc["NoNewPrivileges"] == "yes"
    assert svc["ProtectSystem"] == "strict" and "/var/log/swarm" in svc["ReadWritePaths"]
    assert "NUMBA_CACHE_DIR=/var/cache/swarm" in svc["Environment"]
    # the obeyed command ids survive a restart (companion/state_dir.py); ProtectSystem=strict
    assert "XDG_STATE_HOME=/var/lib/swarm" in svc["Environment"]
    assert svc["StateDirectory"] == "swarm" and svc["StateDirectoryMode"] == "0700"
    assert svc["KillSignal"] == "SIGTERM" and float(svc["TimeoutStopSec"]) >= 5
    assert "MemoryDenyWriteExecute" not in svc  # numba needs W+X pages
    assert unit["Install"]["WantedBy"] == "multi-user.target"


class _BrokenRecorder:
    """A recording whose disk went away: closing it raises."""

    def mark_end(self, outcome: object = None) -> None:
        pass

    def sample(self) -> None:
        pass

    def close(self) -> None:
        raise OSError(5, "Input/output error")


def test_a_failing_close_still_stops_the_simulator(tmp_path: Path) -> None:
    said: list[str] = []
    flight = Flight(FleetRunConfig(vehicles=1), tmp_path, lambda *_: None, said.append)
    flight.procs = _python(tmp_path)
    flight.procs.start("sim", ["import time; time.sleep(60)"])
    result = FlightResult(False, "interrupted")
    flight.wind_down(result, _BrokenRecorder(), None)  # type: ignore[arg-type]
    assert flight.procs.children["sim"].poll() is not None  # stopped, not left running
    assert "sim" in result.exit_codes
    assert said == [
        "fleet: warning: closing the recording failed: OSError(5, 'Input/output error')"
    ]
