"""The test bed's pure parts: the layout, the tc lines, the schedule, the clock offset."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict

import numpy as np
import pytest

from companion.wallclock import offset_from
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.flight import FlightResult
from swarm_tools.fleet.progress import SwarmSummary
from swarm_tools.fleet.supervisor import Fault
from swarm_tools.netbed import impair
from swarm_tools.netbed.analyse import agreement_after, progress_spread, split_after
from swarm_tools.netbed.fleet import on_bed
from swarm_tools.netbed.launch import _relay, result_from, scenario_from, summary_json
from swarm_tools.netbed.plan import address, make_plan
from swarm_tools.netbed.schedule import Scenario, Timeline, halves
from swarm_tools.netbed.wrap import HostWrap


def test_plan_addresses_are_distinct_and_vehicles_in_the_swarm_half() -> None:
    plan = make_plan(10, routers=2)
    addrs = [h.address for h in plan.hosts]
    assert len(set(addrs)) == len(addrs) == 14
    assert all(int(plan.vehicle(i).address.rsplit(".", 1)[1]) < 128 for i in range(10))
    assert int(address("router1").rsplit(".", 1)[1]) < 128
    assert int(address("sim").rsplit(".", 1)[1]) >= 128  # never impaired
    assert plan.namespaces()[0] == "swnb-br"
    with pytest.raises(ValueError):
        make_plan(3, prefix="Bad-Prefix")
    with pytest.raises(ValueError):
        address("vehicle999")


@pytest.mark.parametrize("p", [0.0, 0.1, 0.3, 0.5, 1.0])
def test_loss_values_give_the_fraction_and_never_identification_zero(p: float) -> None:
    values = impair.loss_values(p, seed=3)
    assert abs(len(values) / 256 - p) <= 1 / 256 + 1e-9
    assert 0 not in values and len(set(values)) == len(values)
    assert impair.loss_values(p, seed=3) == values  # seeded
    with pytest.raises(ValueError):
        impair.loss_values(1.5)


def test_tc_lines_match_the_swarm_net_and_redirect_to_the_sink() -> None:
    lines = impair.loss_lines(0.3)
    assert len(lines) == 77 and all("10.77.0.0/25" in x and "sink0" in x for x in lines)
    cut = impair.partition_lines(["10.77.0.3", "10.77.0.4"])
    assert [x.split("match ip dst ")[1].split()[0] for x in cut] == ["10.77.0.3/32", "10.77.0.4/32"]


def test_wrap_puts_each_child_on_its_host_with_its_clock_offset() -> None:
    plan = make_plan(3)
    wrap = HostWrap(plan, {1: 2.0})
    assert wrap("companion0") == ["ip", "netns", "exec", "swnb-vehicle0"]
    assert wrap("companion1")[-1] == "SWARM_WALL_CLOCK_OFFSET=2"
    assert wrap("sim") == ["ip", "netns", "exec", "swnb-sim"]


@pytest.mark.parametrize(
    ("text", "value"), [(None, 0.0), ("", 0.0), ("2", 2.0), ("-1.5", -1.5), ("x", 0.0),
                        ("nan", 0.0), ("1e9", 0.0)],
)  # fmt: skip
def test_wall_clock_offset_is_read_safely(text: str | None, value: float) -> None:
    assert offset_from(text) == value


def _summary(**states: int) -> SwarmSummary:
    nan = float("nan")
    return SwarmSummary(4, 4, Counter(states), 0, 5, 0.0, nan, nan, nan)


def test_timeline_without_partition_only_notes_transit() -> None:
    now = [0.0]
    tl = Timeline(Scenario(), make_plan(4), 4, clock=lambda: now[0])
    tl.step(_summary(form=4))
    assert tl.events == []
    now[0] = 5.0
    tl.step(_summary(transit=4))
    assert tl.events == [("transit", 5.0)]
    assert halves(make_plan(5), 5) == (
        ["vehicle0", "vehicle1"],
        ["vehicle2", "vehicle3", "vehicle4"],
    )


def test_agreement_is_timed_from_the_heal() -> None:
    t = np.arange(0.0, 10.0, 0.1)
    s = np.zeros((len(t), 3))
    s[:, 0] = np.where(t < 6.0, 5.0, 0.0)  # vehicle 0 disagrees until 6 s
    alive = np.ones_like(s, dtype=bool)
    spread = progress_spread(s, alive)
    gap = np.full(len(t), 0.01)
    assert agreement_after(t, spread, gap, since=4.0) == pytest.approx(2.0, abs=0.11)
    assert np.isnan(agreement_after(t, spread, np.full(len(t), 0.5), since=4.0))


def test_the_launcher_process_messages_and_result_round_trip() -> None:
    sc = Scenario(loss=0.3, partition_after=2.0, clock_offsets={1: 2.0}, seed=4)
    assert scenario_from(json.loads(json.dumps(asdict(sc)))) == sc
    fault = Fault(1.5, 2, "died", "exit 1")
    res = FlightResult(False, "why", exit_codes={"sim": 0}, faults=[fault], lost=[2])
    back = result_from(json.loads(json.dumps(asdict(res))))
    assert back.faults == [fault] and back.lost == [2] and back.reason == "why"
    summary = SwarmSummary(4, 4, Counter({"transit": 3, "hold": 1}), 2, 5, 30.0, 0.01, 0.02, 6.0)
    shown: list[tuple[SwarmSummary, float, float | None]] = []
    said: list[str] = []
    line = json.dumps({"progress": summary_json(summary), "elapsed": 3.0, "remaining": None})
    for text in (line, json.dumps({"say": "fleet: companion2 ended"}), "not json\n"):
        _relay(text, lambda s, e, r: shown.append((s, e, r)), said.append)
    assert shown == [(summary, 3.0, None)]
    assert said == ["fleet: companion2 ended", "not json"]


def test_a_router_fleet_on_the_bed_puts_router_k_on_its_own_host() -> None:
    plan = make_plan(4, routers=2)
    cfg = FleetRunConfig.model_validate(
        {"vehicles": 4, "zenoh": {"topology": "router", "routers": 2, "base_port": 9000}}
    )
    bed = on_bed(cfg, plan, "/keys")
    r0, r1 = plan.host("router0").address, plan.host("router1").address
    assert bed.zenoh.router_hosts == [r0, r1]
    assert bed.companion_config(1, None).zenoh.connect == [f"tcp/{r1}:9001", f"tcp/{r0}:9000"]
    wrap = HostWrap(plan)
    assert wrap("router1") == ["ip", "netns", "exec", "swnb-router1"]
    assert wrap("router") == ["ip", "netns", "exec", "swnb-router0"]  # the only one


def test_timeline_loses_the_router_host_once_after_transit(monkeypatch: pytest.MonkeyPatch) -> None:
    downs: list[str] = []
    monkeypatch.setattr(impair, "host_down", downs.append)  # ip needs root: recorded here
    now = [0.0]
    sc = Scenario(router_lost_after=3.0, router_lost=1)
    tl = Timeline(sc, make_plan(4, routers=2), 4, clock=lambda: now[0])
    tl.step(_summary(transit=4))
    now[0] = 2.9
    tl.step(_summary(transit=4))
    assert downs == []
    for now[0] in (3.0, 4.0, 9.0):
        tl.step(_summary(transit=4))
    assert downs == ["swnb-router1"] and tl.events == [("transit", 0.0), ("router_lost", 3.0)]
    assert scenario_from(json.loads(json.dumps(asdict(sc)))) == sc


def test_split_and_reconnect_are_timed_from_the_loss() -> None:
    t = np.arange(0.0, 20.0, 0.1)
    alive = np.ones((len(t), 4), dtype=bool)
    alive[(t >= 6.0) & (t < 8.5), 1] = False  # vehicle 1 unheard for 2.5 s
    alive[(t >= 6.5) & (t < 8.0), 3] = False
    split, back = split_after(t, alive, since=5.0)
    assert split == pytest.approx(2.5, abs=0.11) and back == pytest.approx(3.5, abs=0.11)
    assert split_after(t, np.ones_like(alive), since=5.0) == (0.0, pytest.approx(0.0, abs=0.11))
    alive[t >= 6.0, 1] = False  # never back
    assert np.isnan(split_after(t, alive, since=5.0)[1])
