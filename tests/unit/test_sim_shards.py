"""The simulator's sharding plan and what the parent merges from its workers."""

from __future__ import annotations

import pytest

from sim_bridge.config import FleetConfig, Ports
from sim_bridge.fleet import Fleet
from sim_bridge.sharded import behind_line, merge_status
from sim_bridge.shards import Shard, auto_workers, owner, plan_shards


@pytest.mark.parametrize(("n", "k"), [(1, 1), (4, 2), (244, 2), (244, 3), (5, 4), (7, 16)])
def test_every_vehicle_in_exactly_one_contiguous_slice(n: int, k: int) -> None:
    shards = plan_shards(n, k)
    assert len(shards) == min(n, k)
    assert [i for s in shards for i in s.vehicles] == list(range(n))
    sizes = [len(s.vehicles) for s in shards]
    assert max(sizes) - min(sizes) <= 1 and min(sizes) >= 1
    assert [s.worker for s in shards] == list(range(len(shards)))


def test_244_on_two_workers() -> None:
    a, b = plan_shards(244, 2)
    assert (a.vehicles, b.vehicles) == (range(0, 122), range(122, 244))
    assert b.label == "w1 v122-243"
    assert owner([a, b], 121) is a and owner([a, b], 122) is b
    with pytest.raises(ValueError):
        owner([a, b], 244)


def test_bad_plans_refused() -> None:
    with pytest.raises(ValueError):
        plan_shards(0, 2)
    with pytest.raises(ValueError):
        plan_shards(4, 0)


def test_a_worker_binds_its_vehicles_ports_only() -> None:
    ports = Ports(api_local=100, api_remote=400, gcs_local=700, gcs_remote=999, tcp=2000)
    w1 = plan_shards(4, 2)[1]
    assert w1.ports(ports) == [
        ("udp", 102), ("udp", 702), ("tcp", 2020), ("udp", 103), ("udp", 703), ("tcp", 2030),
    ]  # fmt: skip
    no_gcs = Ports(api_local=100, api_remote=400, gcs_local=None)
    assert Shard(0, range(1)).ports(no_gcs) == [("udp", 100)]
    every = [p for s in plan_shards(10, 3) for p in s.ports(ports)]
    assert len(every) == len(set(every)) == 30  # no port bound twice, none left out


def test_automatic_workers() -> None:
    assert auto_workers(150, 2) == 1
    assert auto_workers(244, 1) == 1
    assert auto_workers(244, 2) == 2
    assert auto_workers(244, 8) == 2
    assert auto_workers(200, 2) == 2


def test_a_fleet_slice_keeps_global_indices() -> None:
    cfg = FleetConfig(vehicles=4, faults=[{"vehicle": 3, "kind": "gps_loss", "at": 0.0}])
    fleet = Fleet(cfg, log=lambda s: None, shard=range(2, 4))
    assert fleet.shard == range(2, 4)
    assert [s.vehicle for s in fleet._faults.due(0.0)] == [3]  # only its own vehicles' faults
    with pytest.raises(ValueError):
        fleet.inject(0, "gps_loss", True)


def test_status_merged_in_shard_order() -> None:
    a = {"ok": True, "t": 2.0, "ready": [True], "armed": [False], "mode": [1], "overruns": 3,
         "ticks": 100, "behind_s": 0.0}  # fmt: skip
    b = {"ok": True, "t": 1.5, "ready": [False], "armed": [True], "mode": [2], "overruns": 1,
         "ticks": 90, "behind_s": 1.5}  # fmt: skip
    m = merge_status([a, b])
    assert m["ready"] == [True, False] and m["armed"] == [False, True] and m["mode"] == [1, 2]
    assert (m["t"], m["overruns"], m["ticks"], m["behind_s"]) == (1.5, 4, 190, 1.5)
    assert len(m["workers"]) == 2
    assert merge_status([a, {"ok": False, "error": "x"}]) == {"ok": False, "error": "x"}


def test_behind_line_per_worker_and_in_total() -> None:
    line = behind_line({0: 1.25, 1: 3.0}, 40.0)
    assert line.startswith("sim: running 3.0 s behind real time at t = 40.0 s")
    assert "w0 1.2 s, w1 3.0 s" in line and "4.2 s over 2 workers" in line
