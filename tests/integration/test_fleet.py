"""`swarm fleet` end to end: real processes (simulator, router, companions), a recording,
a report meeting the formation thresholds, and nothing left behind, normally or on a signal."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from swarm_tools import monitor
from tests.integration import ux_checks
from tests.integration.fleet_files import fleet_file
from tests.integration.ports import PortBlock
from tests.integration.processes import ours, port_free, stop
from tests.integration.sim_helpers import wait_for

pytestmark = pytest.mark.integration


def _write(tmp_path: Path, ports: PortBlock, topology: str, swarm: str, end: float = 33) -> Path:
    """The fleet file; ``end``: where the 10 m-spaced line path ends (north, m)."""
    return fleet_file(
        tmp_path,
        ports,
        swarm,
        companion={
            "formation_altitude": 6,
            "climb_speed": 2.0,
            "mission": {"path": {"end": [end, 3]}},
        },
        zenoh={"topology": topology},
        thresholds={
            "formed_gap_cv": 0.03,
            "formed_radius_rms": 0.05,
            "dwell": 2,
            "transit_gap_cv": 0.08,
            "transit_centroid": 0.1,
        },
    )


def _launch(cfg: Path, out: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "swarm_tools.cli", "fleet", "--config", str(cfg), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip


def test_fleet_through_a_router_flies_records_reports_and_leaves_nothing(
    tmp_path: Path, ports: PortBlock
) -> None:
    cfg = _write(tmp_path, ports, "router", "fleetr")
    out = tmp_path / "out"
    proc = _launch(cfg, out)
    try:
        output, _ = proc.communicate(timeout=240)
    finally:
        stop(proc)
    text = output.decode(errors="replace")
    assert proc.returncode == 0, text[-3000:]
    assert "all 4 vehicles arrived" in text
    m = json.loads((out / "report" / "metrics.json").read_text())
    assert m["formed"] and m["arrived"] and m["vehicles"] == 4
    # The configured thresholds: gap CV and centroid-to-path error all through transit.
    assert m["transit_ok"], (m["transit_gap_cv_max"], m["transit_centroid_path_error_max_m"])
    assert m["min_separation_m"] >= 3.0
    assert m["rejected_messages"] == 0
    for name in ("formation.png", "trajectories_line.png", "shape_line.png", "report.md"):
        assert (out / "report" / name).stat().st_size > 0
    # The recording is plain CSV that numpy reads directly, with every vehicle in it.
    states = np.genfromtxt(
        out / "recording" / "states.csv", delimiter=",", names=True, dtype=None, encoding="utf-8"
    )
    assert set(np.unique(states["vehicle"])) == {0, 1, 2, 3}
    assert {"climb", "form", "transit", "arrived"} <= set(np.unique(states["state"]))
    # One tlog per companion, read by pymavlink and its tools, and played back.
    ux_checks.check_tlogs(out / "tlogs", 4)
    ux_checks.check_replay(out / "tlogs", ports.spare(0), 4)
    # Nothing left behind: no child process, every port free again.
    assert ours(tmp_path) == []
    assert port_free(socket.SOCK_STREAM, ports.zenoh)
    assert all(port_free(socket.SOCK_DGRAM, ports.api_local + i) for i in range(4))
    assert all(port_free(socket.SOCK_DGRAM, ports.api_remote + i) for i in range(4))


def test_fleet_on_a_signal_stops_everything_and_monitor_sees_the_swarm(
    tmp_path: Path, ports: PortBlock
) -> None:
    cfg = _write(tmp_path, ports, "peer", "fleets", end=93)  # still flying when signalled
    out = tmp_path / "out"
    proc = _launch(cfg, out)
    try:
        states = out / "recording" / "states.csv"
        assert wait_for(lambda: states.exists() and ",climb" in states.read_text(), 90.0)
        assert len(set(ours(tmp_path)) - {proc.pid}) == 5  # simulator and four companions
        view = subprocess.run(
            [sys.executable, "-m", "swarm_tools.cli", "monitor", "--config", str(cfg), "--once",
             "--wait", "2"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert view.returncode == 0, view.stderr
        lines = view.stdout.splitlines()
        assert lines[2].split() == list(monitor.NAMES), view.stdout
        rows = [line.split(maxsplit=len(monitor.NAMES) - 1) for line in lines[3:]]
        rows = [r for r in rows if r and r[0].isdigit()]
        assert {r[0] for r in rows} == {"0", "1", "2", "3"}, view.stdout
        for r in rows:  # every vehicle up, heard at its rate, with a daemon status
            cell = dict(zip(monitor.NAMES, r, strict=True))
            assert cell["up"] == "yes" and float(cell["rate[Hz]"]) > 1.0, view.stdout
            assert cell["state"] != "-" and float(cell["age[s]"]) < 3.0, view.stdout
            # The autopilot as its daemon hears it: a 4S pack, a 3D fix, a live link.
            assert 14.0 <= float(cell["batt[V]"]) <= 16.8, view.stdout
            assert 0 < float(cell["batt[%]"]) <= 100, view.stdout
            assert (cell["gps"], cell["ap"]) == ("3d", "ok") and int(cell["sats"]) > 5, view.stdout
            assert cell["mode"] != "-" and float(cell["ap_age[s]"]) < 3.0, view.stdout
        no_browser = _web_monitor(cfg, tmp_path, ports.spare(1))
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130, output.decode(errors="replace")[-3000:]
    assert ours(tmp_path) == []
    assert all(port_free(socket.SOCK_STREAM, ports.zenoh + 1 + i) for i in range(4))
    assert all(port_free(socket.SOCK_DGRAM, ports.api_local + i) for i in range(4))
    # What was recorded before the signal is still reported.
    assert (out / "report" / "metrics.json").exists()
    if no_browser:
        pytest.skip(no_browser)


def _web_monitor(cfg: Path, tmp_path: Path, port: int) -> str | None:
    """``swarm monitor --web`` beside a flying fleet: every vehicle on the page that headless
    Chromium renders, a screenshot with a drawing, and an operator command acknowledged.
    Returns why the browser part was skipped (None when it ran)."""
    web = subprocess.Popen(
        [sys.executable, "-m", "swarm_tools.cli", "monitor", "--config", str(cfg), "--web",
         "--port", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        url = ux_checks.monitor_url(web, 30.0)
        assert url.startswith(f"http://127.0.0.1:{port}/?token="), url
        base = url.partition("?")[0]
        assert ux_checks.status_of(base + "state.json") == 403  # the token is needed
        state = ux_checks.wait_for_page(url, 4, 30.0)
        assert {v["id"] for v in state["vehicles"]} == {0, 1, 2, 3}
        assert all(v["battery_v"] and v["gps_fix"] == 3 for v in state["vehicles"]), state
        assert state["target"] is not None and len(state["path"]) >= 2
        # The operator's command first, while the swarm still flies: on a loaded machine the
        # browser's render once took longer than the rest of the mission.
        token = url.partition("?token=")[2]
        req = urllib.request.Request(
            base + "command", data=b'{"command": "hold", "vehicle": 3}', method="POST",
            headers={"X-Swarm-Token": token},
        )  # fmt: skip
        answer = json.loads(urllib.request.urlopen(req, timeout=30).read())
        assert answer["acknowledged"] == [3], answer
        skipped = None
        if ux_checks.chromium() is None:
            skipped = "Chromium is not installed (apt-get install -y chromium): page not rendered"
        else:
            dom, shot = ux_checks.render_in_chromium(url, tmp_path)
            for vid in range(4):  # a row in the table and a marker on the map, each
                assert f'<tr data-vehicle="{vid}"' in dom, dom[-3000:]
                assert f'<g data-vehicle="{vid}"' in dom, dom[-3000:]
            assert 'id="ring"' in dom and 'id="path"' in dom, dom[-3000:]
            ux_checks.assert_not_blank(shot)
        return skipped
    finally:
        web.send_signal(signal.SIGINT)
        try:
            web.wait(15)
        except subprocess.TimeoutExpired:
            web.kill()
            web.wait(5)
