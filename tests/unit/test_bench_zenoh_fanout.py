"""The pure arithmetic of the Zenoh fan-out benchmark (swarm_tools.bench.zenoh_fanout)."""

from __future__ import annotations

import math

import pytest

from swarm_tools.bench.zenoh_fanout import (
    blocks,
    expected_per_s,
    per_delivery_us,
    project_cores,
    projection,
    summarise,
)
from swarm_tools.bench.zenoh_fanout_node import Spec, schedule, zenoh_settings


def test_blocks_cover_every_vehicle_once_in_order_and_evenly() -> None:
    got = blocks(10, 4)
    assert got == [[0, 1, 2], [3, 4, 5], [6, 7], [8, 9]]
    assert blocks(3, 8) == [[0], [1], [2]]  # never an empty worker


def test_the_brief_s_figure_100_vehicles_hearing_each_other_at_10_hz() -> None:
    assert expected_per_s(100) == pytest.approx(99_000)
    # 100 µs a delivery (a companion's rx thread in a 24-neighbour mesh) → 9.9 cores
    assert project_cores(100.0) == pytest.approx(9.9)
    assert project_cores(10.0, n=10) == pytest.approx(0.009)


def test_per_delivery_is_nan_without_deliveries() -> None:
    assert per_delivery_us(0.5, 10_000) == pytest.approx(50.0)
    assert math.isnan(per_delivery_us(0.5, 0))


def test_projection_takes_the_largest_size_that_held() -> None:
    def leg(n: int, ratio: float, us: float) -> dict:
        u = {"zenoh_threads": us, "router": 1.0, "python_main": 10.0}
        return {"topology": "router", "workers": 4, "security": "plain", "n": n,
                "received_ratio": ratio, "us_per_delivery": u,
                "deliveries_per_s": n * 100.0}  # fmt: skip

    got = projection([leg(10, 1.0, 80.0), leg(40, 0.96, 40.0), leg(80, 0.5, 20.0)])
    assert got["router, 4 workers, plain"]["from_n"] == 40
    assert got["router, 4 workers, plain"]["transport_us"] == 41.0
    assert got["router, 4 workers, plain"]["transport_cores"] == pytest.approx(41 * 0.099, abs=0.01)
    assert got["router, 4 workers, plain"]["most_delivered_per_s"] == 8000.0
    assert projection([leg(80, 0.5, 20.0)]) == {}


def test_the_peer_mesh_is_the_fleet_s_and_the_router_one_link() -> None:
    spec = Spec(swarm="s", n=4, vehicles=[2, 3], topology="peer", port_base=30000)
    z = zenoh_settings(spec, 2)
    assert z.listen == ["tcp/127.0.0.1:30003"]
    assert z.connect == ["tcp/127.0.0.1:30001", "tcp/127.0.0.1:30002"]
    assert z.mode == "peer" and z.security.mode == "plain"
    spec.topology = "router"
    z = zenoh_settings(spec, 2)
    assert (z.mode, z.listen, z.connect) == ("client", [], ["tcp/127.0.0.1:30000"])


def test_schedule_puts_once_and_drains_twice_a_period_at_the_vehicle_s_phase() -> None:
    spec = Spec(swarm="s", n=4, vehicles=[1, 3], topology="peer", port_base=0)
    got = schedule(spec)
    assert [e for e in got if e[1] == "put"] == [
        (pytest.approx(0.025), "put", 0), (pytest.approx(0.075), "put", 1),
    ]  # fmt: skip
    drains = [(round(t, 4), i) for t, kind, i in got if kind == "drain"]
    assert drains == [(0.0125, 0), (0.0375, 1), (0.0625, 0), (0.0875, 1)]
    assert [t for t, _, _ in got] == sorted(t for t, _, _ in got)


def _snap(t: float, received: int, main: float, rx: float, put: float) -> dict:
    threads = {"main": main, "rx": rx, "tx": rx / 2}
    return {"t": t, "received": received, "published": int(10 * t), "late": 0,
            "put_s": put, "drain_s": put / 2, "threads": threads}  # fmt: skip


def test_summarise_charges_cpu_to_deliveries_and_keeps_main_apart() -> None:
    s0 = [_snap(0.0, 0, 0.0, 0.0, 0.0), _snap(0.0, 0, 0.0, 0.0, 0.0)]
    s1 = [_snap(10.0, 5000, 0.2, 0.4, 0.1), _snap(10.0, 5000, 0.2, 0.4, 0.1)]
    r = summarise(10, "router", 2, "plain", s0, s1, {"rx": 1.0}, {"rx": 1.5}, 9, 1.0, 2.0)
    assert r["deliveries_per_s"] == 1000.0
    assert r["received_ratio"] == pytest.approx(1000 / 900, abs=1e-4)
    assert r["cores"] == {"zenoh_threads": 0.12, "router": 0.05, "python_main": 0.04}
    u = r["us_per_delivery"]
    assert (u["zenoh_threads"], u["router"], u["python_main"]) == (120.0, 50.0, 40.0)
    assert u["main_put"] == 20.0
    assert r["projection_n100_cores"]["transport"] == pytest.approx(170 * 0.099, abs=0.01)
