"""``warm_up`` leaves every kernel a flying tick calls compiled (loaded from the cache)."""

from __future__ import annotations

from companion.config import CompanionConfig
from companion.law.separation import separation_guard
from companion.law.speed import clamp_speed, limit_acceleration
from companion.warmup import warm_up
from swarm_tools.cli import main


def test_warm_up_compiles_the_law_and_the_safety_kernels() -> None:
    assert warm_up(CompanionConfig()) >= 0.0
    for kernel in (separation_guard, clamp_speed, limit_acceleration):
        assert kernel.signatures, kernel  # type: ignore[attr-defined]


def test_swarm_warmup_command(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["warmup"]) == 0
    assert "compiled kernels ready" in capsys.readouterr().out
