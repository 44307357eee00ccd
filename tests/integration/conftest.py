"""Fixtures for every integration test."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.integration.ports import PortBlock, take
from tests.integration.processes import kill_ours, stop


@pytest.fixture
def ports() -> PortBlock:
    """This test's own block of loopback ports (see tests/integration/ports.py)."""
    return take()


@pytest.fixture
def reap(tmp_path: Path) -> Iterator[list[subprocess.Popen[bytes]]]:
    """Processes to stop whatever happens; then any child of theirs left (there should be
    none)."""
    procs: list[subprocess.Popen[bytes]] = []
    yield procs
    for p in procs:
        stop(p)
    kill_ours(tmp_path)
