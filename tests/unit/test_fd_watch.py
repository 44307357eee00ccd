"""A companion out of file descriptors in flight cannot take a restarted neighbour's link:
each then flies a ring without the other and both take the same slot (a real run: 3
companions, one at a soft limit below its open descriptors, the neighbour restarted: the
two came to 0.15 m). Short of descriptors, it says so once, counts it and holds; it
resumes once they come back."""

from __future__ import annotations

import logging
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from companion.bus.interface import Inbox
from companion.fd_watch import AT_LIMIT, EVERY, REASON, SPARE, FdWatch, SharedCount
from companion.mission.states import SAFETY_HOLD, SAFETY_RESUME, State
from tests.unit.companion_fakes import companion
from tests.unit.test_companion_tick import _neighbour, _parts, _tick, _to_form

LIMIT = 64


class Descriptors:
    def __init__(self) -> None:
        self.held: int | None = 30

    def count(self) -> int | None:
        return self.held


def test_short_is_said_once_counted_and_its_end_said(caplog: pytest.LogCaptureFixture) -> None:
    fds, counters = Descriptors(), Counter[str]()
    watch = FdWatch("vehicle 1", counters, fds.count, lambda: LIMIT)
    assert watch.short(0.0) is None
    fds.held = LIMIT - SPARE
    assert watch.short(0.5) is None  # looked at most once a second
    with caplog.at_level(logging.WARNING):
        for k in range(10):
            assert watch.short(EVERY * (k + 1)) == REASON
        fds.held = 20
        assert watch.short(EVERY * 12) is None
    assert counters["fd_short"] == 1
    assert caplog.text.count(REASON) == 1 and caplog.text.count("descriptors back") == 1


@pytest.mark.parametrize("held, limit", [(None, LIMIT), (10_000, -1)])
def test_unknown_counts_and_no_limit_are_never_short(held: int | None, limit: int) -> None:
    watch = FdWatch("v", Counter(), lambda: held, lambda: limit)
    assert watch.short(0.0) is None


_NONE_FREE = """
import contextlib, os, resource
from companion.fd_watch import AT_LIMIT, open_descriptors
held = open_descriptors()
assert held is not None and 2 < held < AT_LIMIT, held
soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
resource.setrlimit(resource.RLIMIT_NOFILE, (held + 16, hard))
taken = []
with contextlib.suppress(OSError):
    while len(taken) < 64:  # every descriptor left, taken
        taken.append(os.open(os.devnull, os.O_RDONLY))
counted = open_descriptors()
assert len(taken) < 64, len(taken)
print(held, counted == AT_LIMIT)
"""


def test_this_process_descriptors_are_counted_and_none_free_is_short() -> None:
    """Listing them needs a descriptor: with none free, that is the shortage itself (a
    real run: the listing failed and the watch said "back" while the process was short).
    In a process of its own: none free in pytest's would fail any other thread's open."""
    out = subprocess.run(
        [sys.executable, "-c", _NONE_FREE], capture_output=True, text=True, timeout=60,
        check=True, cwd=Path(__file__).resolve().parents[2],
    ).stdout.split()  # fmt: skip
    assert out[1] == "True"
    counted, held = AT_LIMIT, int(out[0])
    assert FdWatch("v", Counter(), lambda: counted, lambda: held).short(0.0) == REASON


def test_packed_companions_share_one_listing_a_second() -> None:
    calls: list[int] = []
    shared = SharedCount(lambda: calls.append(1) or 40)
    assert [shared() for _ in range(5)] == [40] * 5
    assert len(calls) == 1


def test_a_companion_short_of_descriptors_holds_and_resumes_when_they_come_back() -> None:
    c = companion()
    _, bus = _parts(c)
    bus.alive = frozenset({0, 1})
    fds = Descriptors()
    c.fds = FdWatch(c.name, c.counters, fds.count, lambda: LIMIT)
    _to_form(c)
    seq = iter(range(1, 10_000))
    for _ in range(20):
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive))
    assert c.state is State.FORM
    fds.held = LIMIT - 1
    for _ in range(round((c.cfg.safety.hold_after + 2 * EVERY) / 0.05)):
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive))  # heard all along
    assert c.state is State.HOLD and c.reason == SAFETY_HOLD
    assert c.counters["fd_short"] == 1
    fds.held = 30
    resume_after = c.cfg.safety.resume_after
    assert resume_after is not None
    for _ in range(round((resume_after + 2 * EVERY) / 0.05)):
        _tick(c, Inbox(states=[_neighbour(next(seq))], alive=bus.alive))
    assert c.state is State.FORM and c.reason == SAFETY_RESUME
