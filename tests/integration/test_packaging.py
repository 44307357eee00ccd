"""Packaging that cannot collide: the launcher's children start the same way from any
directory, and a non-editable install runs from outside the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from swarm_tools.fleet.processes import Processes

ROOT = Path(__file__).resolve().parents[2]
DECOY = "raise SystemExit('decoy imported')\n"


def _decoys(where: Path) -> None:
    """Packages named like ours, and a generic ``tools``, in the user's directory."""
    for name in ("tools", "swarm_tools", "companion", "sim_bridge", "swarm_common"):
        (where / name).mkdir()
        (where / name / "__init__.py").write_text(DECOY)
        (where / name / "cli.py").write_text(DECOY)


def test_children_start_from_a_directory_holding_lookalike_packages(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _decoys(tmp_path)
    monkeypatch.chdir(tmp_path)
    children = Processes(tmp_path / "logs")
    proc = children.start("probe", ["--version"])
    assert proc.wait(timeout=60) == 0
    out = (tmp_path / "logs" / "probe.log").read_text()
    assert out.startswith("swarm ") and "decoy" not in out


@pytest.mark.integration
def test_a_non_editable_install_runs_from_outside_the_checkout(tmp_path: Path) -> None:
    source, target = tmp_path / "source", tmp_path / "site"
    junk = shutil.ignore_patterns(".venv", ".git", "build", "out", "*.egg-info", "__pycache__")
    shutil.copytree(ROOT, source, ignore=junk)  # setuptools builds in the source tree
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--wheel-dir",
         str(wheels), str(source)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = wheels.glob("swarm_companion-*.whl")
    with zipfile.ZipFile(wheel) as z:  # the example configs and the monitor's page ship
        names = set(z.namelist())
    shipped = {f"swarm_tools/configs/{p.name}" for p in (ROOT / "config").glob("*.yaml")}
    assert shipped and shipped <= names, sorted(names)
    assert "swarm_tools/web/page.html" in names
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target",
         str(target), str(wheel)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert install.returncode == 0, install.stderr[-2000:]
    assert not (target / "tools").exists()  # no generic top-level module is installed
    work = tmp_path / "elsewhere"
    work.mkdir()
    _decoys(work)
    env = {**os.environ, "PYTHONPATH": str(target)}
    probe = subprocess.run(
        [sys.executable, "-P", "-c",
         "import swarm_tools, companion; print(swarm_tools.__file__); print(companion.__file__)"],
        cwd=work, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert probe.returncode == 0, probe.stderr
    assert all(line.startswith(str(target)) for line in probe.stdout.split()), probe.stdout
    run = subprocess.run(
        [sys.executable, "-P", "-m", "swarm_tools.cli", "--version"],
        cwd=work, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 0 and run.stdout.startswith("swarm "), run.stderr
    listed = subprocess.run(
        [sys.executable, "-P", "-m", "swarm_tools.cli", "config", "copy", "fleet_demo"],
        cwd=work, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert listed.returncode == 0, listed.stderr
    assert (work / "fleet_demo.yaml").read_text() == (ROOT / "config/fleet_demo.yaml").read_text()
