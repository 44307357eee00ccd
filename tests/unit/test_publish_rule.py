"""The shared ``publish_every`` rule with ``publish_repeat``: an urgent or changed state goes
out once more on the next tick (pure; companion and offline simulator both use it)."""

from __future__ import annotations

import numpy as np

from companion.publish_rule import publish_due, repeat_next


def test_a_pending_repeat_sends_a_state_the_period_would_hold() -> None:
    assert not publish_due(4, 0, False, False)
    assert not publish_due(4, 0, False, False, repeat=False)
    assert publish_due(4, 0, False, False, repeat=True)


def test_only_an_urgent_or_changed_state_sent_is_repeated_and_only_when_asked() -> None:
    assert repeat_next(True, True, True, False)
    assert repeat_next(True, True, False, True)
    assert not repeat_next(True, True, False, False)  # periodic: the next one comes anyway
    assert not repeat_next(True, False, True, True)  # not sent (not this vehicle's update)
    assert not repeat_next(False, True, True, True)  # publish_repeat off


def test_element_wise_for_the_offline_simulator() -> None:
    sent = np.array([True, True, True, False])
    urgent = np.array([True, False, False, True])
    changed = np.array([False, True, False, False])
    assert repeat_next(True, sent, urgent, changed).tolist() == [True, True, False, False]
    assert not repeat_next(False, sent, urgent, changed).any()
    held = np.zeros(4, dtype=np.int64)
    pending = np.array([True, False, False, False])
    due = publish_due(4, held, np.zeros(4, bool), np.zeros(4, bool), pending)
    assert due.tolist() == [True, False, False, False]
