"""A state's two copies taken in different drains (companion.bus.overtaken): pure."""

from __future__ import annotations

import pytest

from companion.bus.overtaken import Overtaken


@pytest.mark.parametrize("first_urgent", [True, False])
def test_only_the_same_bytes_from_the_other_key_once_are_a_twin(first_urgent: bool) -> None:
    o, other = Overtaken(), not first_urgent
    assert not o and not o.twin("k", b"a", other)
    o.took("k", b"b", first_urgent)
    assert o
    assert not o.twin("k", b"a", other)  # an older state: other bytes, a replay for the table
    assert not o.twin("j", b"b", other)  # another sender's key
    assert not o.twin("k", b"b", first_urgent)  # the same key again: a replay for the table
    assert o.twin("k", b"b", other) and o.duplicates == 1
    assert not o.twin("k", b"b", other)  # a third copy: a replay for the table
    assert not o


def test_the_same_bytes_keep_their_first_key_a_newer_state_replaces_and_keys_are_bounded() -> None:
    o = Overtaken(cap=3)
    o.took("k", b"1", True)
    o.took("k", b"1", False)  # decoded later from the same drain: still the urgent copy's
    assert o.twin("k", b"1", False)
    o.took("k", b"1", True)
    o.took("k", b"2", True)
    assert not o.twin("k", b"1", False) and o.twin("k", b"2", False)
    for i in range(10):
        o.took(f"v{i}", b"x", True)
    assert len(o._taken) == 3 and o.twin("v9", b"x", False) and not o.twin("v0", b"x", False)
