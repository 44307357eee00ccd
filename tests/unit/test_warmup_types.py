"""A daemon's ticks call the tick's compiled kernels (one ego's progress, the safety filter)
with the argument types ``warm_up`` called them with: numba compiles one specialisation per
set of argument types, so a type warm-up did not use would be compiled during flight, and
a start from a warmed cache would not be fast. Checked on the types themselves, not on the
kernels' compiled signatures (other tests in the process may have compiled more)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

import companion.mission.progress as progress_mod
import companion.safety as safety_mod
from companion.config import CompanionConfig
from companion.mission.states import State
from companion.warmup import warm_up
from tests.unit.companion_fakes import companion
from tests.unit.test_companion_tick import _tick, _to_form

Seen = set[tuple[str, tuple[Any, ...]]]


def _record(monkeypatch: pytest.MonkeyPatch, seen: Seen) -> None:
    """Each call of the two kernels adds (name, numba types of its arguments) to ``seen``."""
    for module, name in ((safety_mod, "guard_and_caps"), (progress_mod, "advance_one")):
        kernel = getattr(module, name)

        def called(*args: Any, _k: Any = kernel, _n: str = name) -> Any:
            seen.add((_n, tuple(_k.typeof_pyval(a) for a in args)))
            return _k(*args)

        monkeypatch.setattr(module, name, called)


def _calls(monkeypatch: pytest.MonkeyPatch, run: Callable[[], object]) -> Seen:
    seen: Seen = set()
    with monkeypatch.context() as m:
        _record(m, seen)
        run()
    return seen


def _fly() -> None:
    c = companion()
    _to_form(c)  # CLIMB's filter (with the climb margin), then FORM's law and progress
    for _ in range(5):
        _tick(c)
    assert c.state is State.FORM


def test_warm_up_calls_each_tick_kernel_with_the_types_a_flying_tick_uses(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    warmed = _calls(monkeypatch, lambda: warm_up(CompanionConfig()))
    flown = _calls(monkeypatch, _fly)
    assert {name for name, _ in flown} == {"guard_and_caps", "advance_one"}
    assert flown <= warmed, sorted(map(str, flown - warmed))
