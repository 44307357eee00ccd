"""The bed soak's pure parts: its fault schedule, separation from tick logs, the pass rule."""

from __future__ import annotations

import math
import sys
from typing import Any

import pytest

from swarm_common.config import load_model
from swarm_tools.bench import soak_rules
from swarm_tools.bench.soak_bed import SPEED, _name, long_fleet, member, table
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.netbed import impair


def test_schedule_cycles_kinds_and_vehicles() -> None:
    plan = soak_rules.schedule(6, 4)
    assert [p.kind for p in plan] == ["kill", "freeze", "loss", "partition", "kill", "freeze"]
    assert [p.vehicle for p in plan] == [0, 1, 2, None, 0, 1]
    assert [p.at_s for p in plan] == [20.0, 80.0, 140.0, 200.0, 260.0, 320.0]
    assert [p.minute for p in plan] == [1, 2, 3, 4, 5, 6]
    assert [p.duration_s for p in plan[:4]] == [0.0, 5.0, 10.0, 10.0]


def test_schedule_custom_kinds_and_bad_input() -> None:
    plan = soak_rules.schedule(3, 10, ("partition", "telemetry"))
    assert [(p.kind, p.vehicle) for p in plan] == [("partition", None), ("telemetry", 1),
                                                   ("partition", None)]  # fmt: skip
    with pytest.raises(ValueError):
        soak_rules.schedule(3, 10, ("reboot",))
    with pytest.raises(ValueError):
        soak_rules.schedule(3, 0)


def _tick(t: float, n: float, e: float) -> dict[str, Any]:
    return {"t": t, "state": "transit", "own": [n, e, -10.0, 0.0, 0.0, 0.0]}


def test_min_separation_pairs_in_the_same_bin_only() -> None:
    logs = [
        [_tick(1.0, 0.0, 0.0), _tick(2.0, 0.0, 0.0)],
        [_tick(1.0, 3.0, 4.0), _tick(2.52, 0.5, 0.0)],  # near vehicle 0 but 0.5 s later
    ]
    assert soak_rules.min_separation(logs, 0.0, 3.0) == pytest.approx(5.0)
    logs[1].append(_tick(2.01, 1.0, 0.0))
    assert soak_rules.min_separation(logs, 0.0, 3.0) == pytest.approx(1.0)
    assert soak_rules.min_separation(logs, 1.5, 3.0) == pytest.approx(1.0)
    assert math.isnan(soak_rules.min_separation(logs, 5.0, 6.0))


def _row(minute: int, **kw: Any) -> dict[str, Any]:
    base = {"minute": minute, "fault": "kill", "recovered_s": 5.0, "min_separation_m": 8.0,
            "ring_p95_m": 0.3, "missing": []}  # fmt: skip
    return {**base, **kw}


FLAT = {"simulator": [(0.0, 100.0, 17), (60.0, 101.0, 17)]}


def test_verdict_passes_a_clean_soak() -> None:
    assert soak_rules.verdict([_row(1), _row(2)], FLAT, 3.0) == []


@pytest.mark.parametrize(
    ("change", "word"),
    [
        ({"recovered_s": None}, "not recovered"),
        ({"min_separation_m": 2.9}, "separation"),
        ({"ring_p95_m": 2.5}, "ring p95"),
        ({"ring_p95_m": math.nan}, "ring p95"),
        ({"missing": [3]}, "not running"),
    ],
)
def test_verdict_fails_each_clause(change: dict[str, Any], word: str) -> None:
    why = soak_rules.verdict([_row(1), _row(2, **change)], FLAT, 3.0)
    assert len(why) == 1 and why[0].startswith("minute 2") and word in why[0]


def test_verdict_resources_and_empty() -> None:
    grew = {"companion 1": [(0.0, 200.0, 60), (30.0, 240.0, 60), (60.0, 251.0, 66)]}
    why = soak_rules.verdict([_row(1)], grew, 3.0)
    assert why == ["companion 1 RSS 200 → 251 MB", "companion 1 fds 60 → 66"]
    at_limit = {"companion 1": [(0.0, 200.0, 60), (60.0, 250.0, 65)]}
    assert soak_rules.verdict([_row(1)], at_limit, 3.0) == []
    gone = {"companion 1": [(0.0, 200.0, 60), (60.0, math.nan, -1)]}  # one sample left
    assert soak_rules.verdict([_row(1)], gone, 3.0) == []
    assert soak_rules.verdict([], {}, 3.0) == ["no fault was flown"]


def test_process_names_from_command_lines() -> None:
    py = ["/venv/python", "-P", "-m", "swarm_tools.cli"]
    assert _name([*py, "companion", "--config", "/o/configs/companion7.yaml"], "/o") == (
        "companion 7"
    )
    assert _name([*py, "sim", "--config", "/o/configs/sim.yaml"], "/o") == "simulator"
    assert _name(["/p", "-m", "swarm_tools.netbed.launch", "/o/job.json"], "/o") == "launcher"
    assert _name([*py, "router", "--keys", "/o/keys", "--router-id", "1"], "/o") == "router 1"
    assert _name([*py, "record", "/o/x"], "/o") is None


def test_the_relay_hub_is_the_flights_by_the_beds_namespaces() -> None:
    """The hub's command line (netbed.run._relays) names no flight folder: it is found by
    the bed's namespaces in its --link arguments, and sampled like the companions."""
    hub = [sys.executable, "-P", "-m", "swarm_tools.netbed.hub",
           "--link", "swnbq-vehicle0", "10.77.0.2:7450", "127.0.0.1:7450",
           "--link", "swnbq-vehicle1", "10.77.0.3:7451", "127.0.0.1:7451",
           "--delay", "0.05"]  # fmt: skip
    assert member(hub, "/o", "swnbq") == "relay hub"
    assert member(hub, "/o", "swnbx") is None  # another bed's hub
    companion = [sys.executable, "-P", "-m", "swarm_tools.cli", "companion", "--config",
                 "/o/configs/companion3.yaml"]  # fmt: skip
    assert member(companion, "/o", "swnbq") == "companion 3"
    assert member(companion, "/elsewhere", "swnbq") is None
    assert member(["ip", "netns", "exec", "swnbq-vehicle3", *companion], "/o", "swnbq") is None
    assert member([], "/o", "swnbq") is None


def test_cpu_share_counts_a_successors_time_from_zero() -> None:
    assert soak_rules.cpu_percent([(0.0, 100.0, 17, 1.0), (60.0, 100.0, 17, 7.0)]) == 10.0
    restarted = [(0.0, 200.0, 45, 10.0), (30.0, 200.0, 45, 13.0), (60.0, 200.0, 45, 2.0)]
    assert soak_rules.cpu_percent(restarted) == pytest.approx(100.0 * 5.0 / 60.0)
    assert math.isnan(soak_rules.cpu_percent([(0.0, 100.0, 17), (60.0, 100.0, 17)]))
    gone = [(0.0, 100.0, 17, 1.0), (60.0, math.nan, -1, math.nan)]
    assert math.isnan(soak_rules.cpu_percent(gone))


def test_the_hubs_samples_are_in_the_rule_and_the_table() -> None:
    hub = [(0.0, 30.0, 60, 0.5), (60.0, 50.0, 60, 6.5)]
    assert soak_rules.verdict([_row(1)], {"relay hub": hub}, 3.0) == ["relay hub RSS 30 → 50 MB"]
    r = {"rows": [], "samples": {"relay hub": hub, "simulator": FLAT["simulator"]}}
    lines = table(r).splitlines()
    assert "| relay hub | 30 → 50 | 60 → 60 | 10.0 |" in lines
    assert "| simulator | 100 → 101 | 17 → 17 | - |" in lines  # an older soak's samples


def test_loss_both_ways_keys_on_the_swarm_subnet() -> None:
    out = impair.loss_lines(0.5, incoming=True)
    assert len(out) == 128
    assert all(" ingress " in x and "match ip src 10.77.0.0/25" in x for x in out)
    assert all(" egress " in x and "match ip dst" in x for x in impair.loss_lines(0.5))


def test_the_bed_soak_flies_a_path_and_a_battery_longer_than_itself() -> None:
    cfg = long_fleet(load_model("config/fleet_demo.yaml", FleetRunConfig), 30.0, 10)
    assert cfg.sim.battery_minutes > 30.0 + 5.0  # the demo's 25-min pack landed the first run
    path = cfg.companion.mission.path
    assert (path.end[0] - path.start[0]) / SPEED / 60.0 >= 30.0
