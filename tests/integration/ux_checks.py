"""Checks of what a flight leaves for its users: per-vehicle tlogs read by pymavlink's
tools, their replay, and the web monitor rendered in headless Chromium."""

from __future__ import annotations

import itertools
import json
import os
import select
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
from pymavlink import mavutil

BIN = Path(sys.executable).parent
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip

# mavgraph.py calls Axes.plot_date, which matplotlib 3.10 removed: run it with that one
# call mapped onto Axes.plot (its own parsing of the tlog is what is tested).
MAVGRAPH = """
import runpy, sys
import matplotlib.axes
def plot_date(self, x, y, fmt="o", tz=None, xdate=True, ydate=False, **kw):
    return self.plot(x, y, fmt, **kw)
if not hasattr(matplotlib.axes.Axes, "plot_date"):
    matplotlib.axes.Axes.plot_date = plot_date
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def check_tlogs(folder: Path, vehicles: int) -> None:
    """One tlog per vehicle, each only its own autopilot's, in time order, with heartbeats
    that ``mavlogdump.py`` and ``mavflightmodes.py`` read."""
    for i in range(vehicles):
        path = folder / f"vehicle{i}.tlog"
        log = mavutil.mavlink_connection(str(path))
        times, systems, kinds = [], set(), set()
        while (m := log.recv_msg()) is not None:
            times.append(m._timestamp)
            kinds.add(m.get_type())
            if m.get_srcComponent() != 191:
                systems.add(m.get_srcSystem())
        log.close()
        assert len(times) > 50, (path, len(times))
        assert all(b >= a for a, b in itertools.pairwise(times)), path
        assert systems == {i + 1}, (path, systems)  # no other vehicle's messages in it
        assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED"} <= kinds, (path, kinds)
    tool = [sys.executable, str(BIN / "mavlogdump.py"), "--types", "HEARTBEAT", "--no-timestamps"]
    dump = subprocess.run([*tool, str(folder / "vehicle0.tlog")], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert dump.returncode == 0 and "HEARTBEAT" in dump.stdout, dump.stderr[-1000:]
    modes = subprocess.run([sys.executable, str(BIN / "mavflightmodes.py"),
                            str(folder / "vehicle0.tlog")],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
    assert modes.returncode == 0 and "OFFBOARD" in modes.stdout.upper(), modes.stdout[-2000:]
    graph = folder / "altitude.png"
    drawn = subprocess.run([sys.executable, "-c", MAVGRAPH, str(BIN / "mavgraph.py"), "--output",
                            str(graph), str(folder / "vehicle0.tlog"),
                            "GLOBAL_POSITION_INT.relative_alt"],
                           capture_output=True, text=True, timeout=120,
                           env={**os.environ, "MPLBACKEND": "Agg"})  # fmt: skip
    assert drawn.returncode == 0 and graph.stat().st_size > 0, drawn.stderr[-2000:]


def check_replay(folder: Path, port: int, vehicles: int) -> None:
    """``swarm replay`` sends every autopilot's messages to a UDP port."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", port))
        rx.settimeout(0.5)
        proc = subprocess.Popen(
            [sys.executable, "-m", "swarm_tools.cli", "replay", str(folder), "--speed", "0",
             "--to", f"udpout:127.0.0.1:{port}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        mav = mavutil.mavlink.MAVLink(None)
        systems: set[int] = set()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(systems) < vehicles:
            try:
                for m in mav.parse_buffer(rx.recv(4096)) or []:
                    systems.add(m.get_srcSystem())
            except TimeoutError:
                if proc.poll() is not None:
                    break
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert systems == set(range(1, vehicles + 1)), (systems, out)


def monitor_url(proc: subprocess.Popen, timeout: float) -> str:
    """The URL (with its token) a ``swarm monitor --web`` prints on its merged stdout."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout
    seen = b""
    while time.monotonic() < deadline:
        if not select.select([proc.stdout], [], [], 0.5)[0]:
            continue
        line = proc.stdout.readline()
        if not line:
            break
        seen += line
        if line.startswith(b"monitor: http://"):
            return line.split()[1].decode()
    raise AssertionError(f"the web monitor printed no URL: {seen[-2000:]!r}")


def status_of(url: str) -> int:
    """The HTTP status a GET of ``url`` gets."""
    try:
        return int(urllib.request.urlopen(url, timeout=5).status)
    except urllib.error.HTTPError as err:
        return err.code


def wait_for_page(url: str, vehicles: int, timeout: float) -> dict:
    """The monitor's state once every vehicle has a position and a status (its daemon's,
    which comes at its own rate, after the first state), else AssertionError. ``url``: the
    printed one, ``http://HOST:PORT/?token=T``."""
    base, _, query = url.partition("?")
    deadline = time.monotonic() + timeout
    state: dict = {}
    while time.monotonic() < deadline:
        try:
            page = f"{base}state.json?{query}"
            state = json.loads(urllib.request.urlopen(page, timeout=2).read())
            placed = [v for v in state["vehicles"] if v.get("north") is not None and "state" in v]
            if len(placed) >= vehicles:
                return state
        except OSError:
            pass
        time.sleep(0.3)
    raise AssertionError(f"the monitor never showed {vehicles} vehicles: {state}")


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def render_in_chromium(url: str, out: Path) -> tuple[str, Path]:
    """The page's DOM after its scripts ran, and a screenshot of it (PNG)."""
    binary = chromium()
    assert binary is not None
    shot = out / "monitor.png"
    with tempfile.TemporaryDirectory() as profile:
        common = [binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--window-size=1500,900"]
        dom = subprocess.run([*common, "--dump-dom", url], capture_output=True, text=True,
                             timeout=90)  # fmt: skip
        assert dom.returncode == 0, dom.stderr[-2000:]
    with tempfile.TemporaryDirectory() as profile:
        common = [binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--window-size=1500,900"]
        run = subprocess.run([*common, f"--screenshot={shot}", url], capture_output=True,
                             text=True, timeout=90)  # fmt: skip
        assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    return dom.stdout, shot


def assert_not_blank(png: Path) -> None:
    """A screenshot with a drawing in it: many colours, and not one flat background."""
    import matplotlib.image

    img = np.asarray(matplotlib.image.imread(png))[..., :3]
    flat = img.reshape(-1, 3)
    colours = len(np.unique(np.round(flat * 255).astype(np.uint8), axis=0))
    background = np.mean(np.all(np.abs(flat - np.median(flat, axis=0)) < 0.02, axis=1))
    assert img.shape[0] > 300 and img.shape[1] > 600, img.shape
    assert colours > 20 and background < 0.98, (colours, background)
