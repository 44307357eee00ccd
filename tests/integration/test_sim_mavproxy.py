"""MAVProxy (a test dependency) run headless against the simulator, as a user would.

MAVProxy listens on the GCS link like QGC on 14550, with its commands on stdin (a pipe, so
no terminal is needed) and ``--no-state`` (no logs written): it must see no loss on a clean
link, fetch the parameters in under 2 s (MAVProxy reads @PARAM/param.pck over FTP first;
both personas serve it, so this is one FTP download one second after the vehicle, by
MAVProxy's own 1 Hz fetch check; the time is printed for docs/sim_bridge.md), upload a
mission with ``wp load`` and list it back with ``wp list``.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for

pytestmark = pytest.mark.integration

# QGC WPL 110: home, take-off, two waypoints, land (MAV_CMD 16, 22, 16, 16, 21).
MISSION = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t47.397742\t8.545594\t10.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.398000\t8.545594\t15.0\t1
3\t0\t3\t16\t0\t0\t0\t0\t47.398000\t8.546000\t15.0\t1
4\t0\t3\t21\t0\t0\t0\t0\t47.398000\t8.546000\t0.0\t1
"""
LINK = re.compile(r"link 1 OK \((\d+) packets, .* (\d+) lost, ([\d.]+)% loss")
ITEM = re.compile(r"^(\d+) (\d+) (-?[\d.]+) (-?[\d.]+) (-?[\d.]+) p1=")


def _mavproxy() -> str | None:
    here = Path(sys.executable).parent / "mavproxy.py"
    return str(here) if here.exists() else shutil.which("mavproxy.py")


class _Console:
    """MAVProxy's output, line by line with its arrival time, read on a thread."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: list[tuple[float, str]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append((time.monotonic(), line.rstrip().split("> ")[-1]))

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def when(self, pattern: str, after: float = 0.0) -> float | None:
        """When a line matching ``pattern`` arrived (after ``after``); None if none yet."""
        rx = re.compile(pattern)
        return next((t for t, line in list(self.lines) if t > after and rx.search(line)), None)

    def wait(self, pattern: str, timeout: float, after: float = 0.0) -> float:
        assert wait_for(lambda: self.when(pattern, after) is not None, timeout), (
            pattern, self.text(),
        )  # fmt: skip
        return self.when(pattern, after) or 0.0

    def text(self) -> str:
        return "\n".join(line for _, line in self.lines)[-3000:]


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_mavproxy_headless_no_loss_params_and_mission(
    persona: str, ports: PortBlock, tmp_path: Path
) -> None:
    exe = _mavproxy()
    if exe is None:
        pytest.skip("mavproxy.py not installed (pip install '.[test]')")
    (tmp_path / "mission.txt").write_text(MISSION)
    with running(fleet_config(ports, vehicles=1, persona=persona)):
        proc = subprocess.Popen(
            [exe, f"--master=udpin:127.0.0.1:{ports.gcs_remote}", "--no-state"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, cwd=tmp_path,
        )  # fmt: skip
        console = _Console(proc)
        try:
            seen = console.wait(r"Detected vehicle 1:1", 30.0)
            console.send("set streamrate 5")  # ArduPilot streams nothing unasked
            got = console.wait(r"Received \d+ parameters", 15.0)
            print(f"MAVProxy {persona}: parameters {got - seen:.2f} s after the vehicle")
            assert got - seen < 2.0, console.text()
            console.send("wp load mission.txt")
            console.wait(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 10.0)
            asked = time.monotonic()
            console.send("wp list")
            assert wait_for(
                lambda: len([1 for t, line in console.lines if t > asked and ITEM.match(line)])
                >= 5, 10.0,
            ), console.text()  # fmt: skip
            items = [ITEM.match(line) for t, line in console.lines if t > asked]
            listed = [(int(m[1]), float(m[5])) for m in items if m is not None]
            assert listed == [(16, 488.0), (22, 10.0), (16, 15.0), (16, 15.0), (21, 0.0)]
            wait_for(lambda: time.monotonic() - seen > 6.0, 10.0)  # a few seconds of traffic
            asked = time.monotonic()
            console.send("link")
            console.wait(r"link 1 OK", 5.0, asked)
            link = [LINK.search(line) for t, line in console.lines if t > asked]
            m = next(m for m in link if m is not None)
            packets, lost, loss = int(m[1]), int(m[2]), float(m[3])
            print(f"MAVProxy {persona}: {packets} packets, {lost} lost, {loss:.1f} % loss")
            assert packets > 40 and loss < 1.0, console.text()
            assert "Wrong mission type" not in console.text()
        finally:
            assert proc.stdin is not None
            proc.stdin.close()  # end of input: MAVProxy exits
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
