"""The launcher's verdict at the mission's end: landed is not arrived."""

from __future__ import annotations

from swarm_tools.fleet.flight import mission_end


def _st(state: str, phase: int) -> dict[str, object]:
    return {"state": state, "phase": phase}


def test_every_vehicle_at_the_end_of_the_path_is_a_success() -> None:
    res = mission_end(
        3, {0: _st("arrived", 2), 1: _st("landed", 2), 2: _st("arrived", 2)}, set(), 33.6
    )
    assert res.success and res.reason == "all 3 vehicles arrived in 33.6 s"


def test_vehicles_the_safety_filter_landed_on_the_way_are_a_failure() -> None:
    res = mission_end(
        3, {0: _st("landed", 0), 1: _st("arrived", 2), 2: _st("landed", 1)}, set(), 2.8
    )
    assert not res.success
    assert res.reason == (
        "1 of 3 vehicles arrived in 2.8 s; landed short of the path's end: vehicle 0, vehicle 2"
    )


def test_a_vehicle_given_up_on_or_never_heard_is_not_arrived() -> None:
    res = mission_end(3, {0: _st("arrived", 2), 1: _st("arrived", 2)}, {1}, 40.0)
    assert not res.success
    assert res.reason == (
        "1 of 3 vehicles arrived in 40.0 s; landed short of the path's end: vehicle 2; "
        "lost companion1"
    )
