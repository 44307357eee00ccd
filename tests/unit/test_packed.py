"""Packed hosting: how a fleet splits into hosts, and a host that cannot build one member."""

from __future__ import annotations

import math
import threading
from typing import Any, cast

import pytest

from companion.config import CompanionConfig
from companion.daemon import Companion
from companion.packed import build_all, run_all
from swarm_tools.bench.fleet_scale import ring_radius
from swarm_tools.fleet.config import FleetRunConfig


def test_a_fleet_is_hosted_a_process_each_by_default_and_k_per_process_when_packed() -> None:
    assert FleetRunConfig(vehicles=3).companion_hosts() == {
        "companion0": [0], "companion1": [1], "companion2": [2],
    }  # fmt: skip
    hosts = FleetRunConfig(vehicles=7, packed=3).companion_hosts()
    assert hosts == {"pack0": [0, 1, 2], "pack1": [3, 4, 5], "pack2": [6]}
    assert FleetRunConfig(vehicles=2, packed=10).companion_hosts() == {"pack0": [0, 1]}
    with pytest.raises(ValueError):
        FleetRunConfig(vehicles=2, packed=-1)


class _Fake:
    def __init__(self, vehicle: int, log: list[str]) -> None:
        self.name = f"vehicle {vehicle}"
        self.log = log

    def shutdown(self) -> None:
        self.log.append(f"shutdown {self.name}")

    def run(self, stop: threading.Event) -> None:
        self.log.append(f"run {self.name}")
        stop.wait()
        self.shutdown()


def test_a_member_that_cannot_be_built_closes_those_built_before_it() -> None:
    log: list[str] = []

    def build(cfg: CompanionConfig, vehicle: int) -> Companion:
        if vehicle == 2:
            raise OSError("address in use")
        return cast(Companion, _Fake(vehicle, log))

    members = [(CompanionConfig(), v) for v in range(4)]
    with pytest.raises(OSError, match="address in use"):
        build_all(members, build)
    assert log == ["shutdown vehicle 0", "shutdown vehicle 1"]


def test_every_member_runs_on_its_own_thread_until_stopped() -> None:
    log: list[str] = []
    fakes: list[Any] = [_Fake(v, log) for v in range(3)]
    stop = threading.Event()
    host = threading.Thread(target=run_all, args=(fakes, stop))
    host.start()
    for _ in range(200):
        if len(log) == 3:
            break
        threading.Event().wait(0.01)
    assert sorted(log) == ["run vehicle 0", "run vehicle 1", "run vehicle 2"]
    stop.set()
    host.join(5.0)
    assert not host.is_alive() and log.count("shutdown vehicle 1") == 1


def test_the_scaled_ring_keeps_the_chord_at_least_twice_the_safety_distance() -> None:
    for n in (2, 10, 100, 244):
        r = ring_radius(n, 3.0)
        assert 2 * r * math.sin(math.pi / n) >= 6.0 - 1e-9 and r >= 20.0
    assert ring_radius(244, 5.0) == pytest.approx(5.0 / math.sin(math.pi / 244))


def test_a_pack_freezes_the_collector_once_and_its_members_leave_it_to_the_host(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A full collection pauses every member of a pack: the host freezes once, not each
    member at its loop's start (a lone daemon, on its main thread, freezes for itself)."""
    import companion.daemon as daemon
    import companion.packed as packed
    from tests.unit.companion_fakes import companion

    calls: list[str] = []
    monkeypatch.setattr(packed, "freeze_after_start", lambda: calls.append("host") or 0)
    monkeypatch.setattr(daemon, "freeze_after_start", lambda: calls.append("member") or 0)
    stop = threading.Event()
    stop.set()  # each loop ends at once, after its start-up
    run_all([companion(vehicle=v) for v in range(3)], stop)
    assert calls == ["host"]
    companion().run(stop)  # this test's thread is the main one: a daemon of its own
    assert calls == ["host", "member"]
