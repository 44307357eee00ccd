"""Fixtures for every integration test."""

from __future__ import annotations

import pytest

from tests.integration.ports import PortBlock, take


@pytest.fixture
def ports() -> PortBlock:
    """This test's own block of loopback ports (see tests/integration/ports.py)."""
    return take()
