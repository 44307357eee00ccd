"""The multi-host test bed, for real (root): the impairments measured, a partition flown.

Every host is a network namespace on a bridge (swarm_tools.netbed); nothing is mocked.
Ports are inside the bed's own namespaces (12000-12999 of this suite's range)."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import yaml
import zenoh

from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.netbed import impair
from swarm_tools.netbed.analyse import analyse
from swarm_tools.netbed.bed import Bed, cleanup, namespaces
from swarm_tools.netbed.plan import make_plan
from swarm_tools.netbed.probe import probe
from swarm_tools.netbed.run import fly
from swarm_tools.netbed.schedule import Scenario
from tests.integration.ports import PortBlock
from tests.integration.processes import lines_until

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("ip") is None or shutil.which("tc") is None,
    reason="the network-namespace test bed needs root and the ip and tc programs",
)
PREFIX = "swnbt"


def test_probe_measures_the_loss_the_partition_and_the_relay_delay() -> None:
    with Bed(make_plan(2, prefix=PREFIX)) as bed:
        a, b = bed.plan.vehicle(0), bed.plan.vehicle(1)
        assert probe(a.netns, b.netns, b.address, 12001, 100).loss == 0.0
        impair.prepare(a.netns)
        impair.set_loss(a.netns, 0.3, seed=1)
        lossy = probe(a.netns, b.netns, b.address, 12002, 512)  # two cycles of the id byte
        assert 0.27 <= lossy.loss <= 0.33, lossy.line()
        assert 0 < impair.dropped(a.netns) <= lossy.sent - lossy.received  # the filter's
        impair.partition(a.netns, [b.address])
        assert probe(a.netns, b.netns, b.address, 12003, 100).received == 0
        impair.clear(a.netns, impair.PARTITION_PRIO)
        impair.clear(a.netns, impair.LOSS_PRIO)
        assert probe(a.netns, b.netns, b.address, 12004, 100).loss == 0.0
        # The hub (one process for every link, here in this test's namespace) owns its
        # listener on vehicle 1's address in vehicle 1's namespace.
        relay = [sys.executable, "-m", "swarm_tools.netbed.hub", "--delay", "0.2",
                 "--link", b.netns, f"{b.address}:12010", "127.0.0.1:12011"]  # fmt: skip
        with subprocess.Popen(relay, stdout=subprocess.PIPE) as rp:
            assert rp.stdout is not None
            assert lines_until(rp.stdout, lambda _: True, 10.0), "the relay never started"
            slow = probe(a.netns, b.netns, b.address, 12010, 100, 0.005, tcp_to=12011)
            rp.terminate()
        # At least what was asked; the upper bound only says the relay is not stuck (load).
        assert slow.received == 100 and 195.0 <= slow.delay_ms(50) <= 500.0, slow.line()
    assert namespaces(PREFIX) == []


def test_the_bed_is_removed_on_an_exception_and_leftovers_by_prefix() -> None:
    with pytest.raises(RuntimeError), Bed(make_plan(2, prefix=PREFIX)):
        assert len(namespaces(PREFIX)) == 5
        raise RuntimeError("boom")
    assert namespaces(PREFIX) == []
    subprocess.run(["ip", "netns", "add", f"{PREFIX}-left"], check=True)
    assert cleanup(PREFIX) == [f"{PREFIX}-left"] and namespaces(PREFIX) == []


FLEET = {
    "name": "nbt", "vehicles": 4,
    "sim": {"origin": {"lat": 47.397742, "lon": 8.545594, "alt": 488.0},
            "homes": {"layout": "random_box", "size": 20, "min_spacing": 4, "seed": 7},
            "ready_after": 1, "ports": {"api_local": 12580, "api_remote": 12540}},
    "companion": {
        "swarm": "nbt", "formation_altitude": 6, "climb_speed": 3.0,
        "law": {"radius": 8, "comm_range": 200, "v_max": 5, "a_max": 3, "safety_distance": 3},
        "mission": {"path": {"kind": "line", "start": [10, 10], "end": [70, 10], "spacing": 15},
                    "transit_speed": 3.0},
        "safety": {"max_speed_xy": 5, "safety_distance": 3,
                   "geofence": {"min_alt": 2, "max_alt": 40, "centre": [40, 10], "radius": 100}},
    },
    "zenoh": {"topology": "peer", "base_port": 12450},
    "time_limit": 90, "linger": 1, "animation": False,
}  # fmt: skip


def _loopback_only(port: int) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{port}"]')
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


@pytest.mark.skipif(
    not os.environ.get("SWARM_NETBED_FLIGHT"),
    reason="opt-in (SWARM_NETBED_FLIGHT=1): the flight takes 49-82 s on the shared machine, "
    "over the gate's 60 s budget for it",
)
def test_partition_and_heal_without_an_operator_with_one_clock_two_seconds_off(
    tmp_path: Path, ports: PortBlock
) -> None:
    """4 vehicles on 4 hosts, TLS on; cut in two halves for 6 s in transit, healed; companion
    1's wall clock is 2 s ahead. Nobody says 'start': a vehicle whose safety filter held it
    resumes by itself. No separation violation at any time, every vehicle arrives, one
    progress value and one ring within 10 s of the heal."""
    cfg = FleetRunConfig.model_validate(FLEET)
    (tmp_path / "fleet.yaml").write_text(yaml.safe_dump(FLEET))
    sc = Scenario(partition_after=2.0, partition_for=6.0, clock_offsets={1: 2.0})
    home = os.readlink("/proc/thread-self/ns/net")
    # What an earlier test in this process does: Zenoh's runtime threads now exist here, in
    # this namespace (a launcher session opened in the operator's would use them).
    zenoh.open(_loopback_only(ports.zenoh)).close()
    res = fly(cfg, tmp_path, sc, threading.Event(), prefix=PREFIX)
    assert os.readlink("/proc/thread-self/ns/net") == home
    assert namespaces(PREFIX) == []
    assert res.flight.success, res.flight.reason
    assert {"partition", "heal"} <= set(res.events) and "resume" not in res.events
    assert sum(res.dropped.values()) > 0  # the partition did cut traffic
    fig = analyse(tmp_path / "recording", res.events)
    assert fig["min_separation_m"] >= fig["safety_distance_m"], fig
    assert fig["agreement_after_heal_s"] <= 10.0, fig


@pytest.mark.skipif(
    not os.environ.get("SWARM_NETBED_FLIGHT"),
    reason="opt-in (SWARM_NETBED_FLIGHT=1): a bed flight takes about a minute or more on the "
    "shared machine, over the gate's budget for it",
)
def test_the_host_of_one_of_two_routers_lost_in_transit_the_swarm_continues(
    tmp_path: Path,
) -> None:
    """4 vehicles on 4 hosts as TLS clients of two meshed routers, each router on a host of
    its own; 2 s into transit router 1's host loses its link for good. Vehicles 1 and 3 (its
    clients) move to router 0: every vehicle arrives, nobody closer than the safety distance,
    every vehicle heard again, one progress value and one ring again after the loss."""
    data = {**FLEET, "zenoh": {"topology": "router", "routers": 2, "base_port": 12450}}
    cfg = FleetRunConfig.model_validate(data)
    res = fly(cfg, tmp_path, Scenario(router_lost_after=2.0, router_lost=1), threading.Event(),
              prefix=PREFIX)  # fmt: skip
    assert namespaces(PREFIX) == []
    assert res.flight.success, res.flight.reason
    assert "router_lost" in res.events
    fig = analyse(tmp_path / "recording", res.events)
    assert fig["min_separation_m"] >= fig["safety_distance_m"], fig
    # Every vehicle heard again and one progress value and one ring again (the issue sets
    # no time for (c); measured 4.1 s and 12.5 s with the linger guard, docs/reliability.md).
    assert math.isfinite(fig["reconnect_s"]) and math.isfinite(fig["agreement_after_loss_s"]), fig
    # The split: lease 2 s + the moved clients' 2 s dial of their lost router (+ 1 s counted
    # as silence); it was 11 s while closing the link to the lost host blocked the surviving
    # router's RX threads for Zenoh's 10 s SO_LINGER (now off: swarm router
    # --linger-guard-ms). Measured 3.1 s on this fleet; 8 s leaves a loaded host a margin and
    # still fails the old 11 s (docs/reliability.md (c), "Why 11 s").
    assert fig["split_s"] < 8.0, fig
    routers = [(tmp_path / "logs" / f"router{k}.log").read_text() for k in range(2)]
    assert all("listening on" in r for r in routers)  # both ran, on their own hosts
