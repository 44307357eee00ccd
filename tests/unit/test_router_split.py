"""The router-lost bench's split: the longest silence from the last sample before the loss."""

from __future__ import annotations

from swarm_tools.bench.router_split import longest_gap


def test_the_split_runs_from_the_last_sample_before_the_loss() -> None:
    heard = [0.0, 0.05, 0.1, 4.0, 4.05, 4.1, 4.6]
    assert longest_gap(heard, 0.12) == 3.9
    assert longest_gap(heard, 4.02) == 0.5  # the gap before the loss is not counted


def test_nothing_heard_on_one_side_is_no_split() -> None:
    assert longest_gap([1.0, 2.0], 3.0) is None
    assert longest_gap([4.0], 3.0) is None
    assert longest_gap([], 0.0) is None
