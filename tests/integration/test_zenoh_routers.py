"""Two meshed Zenoh routers on loopback (real `swarm router` processes, mutual TLS and access
control as a fleet file makes them): two companions' sessions, each a client of a different
router, hear each other through the mesh; the first router is killed and the client it had
moves to the other one and hears its neighbour again."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from companion.bus.zenoh_bus import zenoh_config
from swarm_common.identities import vehicle_cn
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.flight import keys_dir, router_args
from tests.integration.ports import PortBlock

pytestmark = pytest.mark.integration

SWARM = "rtrtest"
# `swarm router` without importing every other subcommand (a few s less per router)
ROUTER = [sys.executable, "-P", "-c",
          "import argparse, sys; from swarm_tools import router as r; "
          "p = argparse.ArgumentParser(); r.add_arguments(p); "
          "sys.exit(r.main(p.parse_args()))"]  # fmt: skip


def _listening(port: int, proc: subprocess.Popen[bytes], timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.1)
    return False


class Heard:
    """Monotonic times of the samples a callback got (it only appends under a lock)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.times: list[float] = []

    def __call__(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.times.append(time.monotonic())

    def since(self, t: float) -> int:
        with self._lock:
            return sum(1 for x in self.times if x > t)


@pytest.fixture
def routers(
    tmp_path: Path, ports: PortBlock
) -> Iterator[tuple[FleetRunConfig, str, list[subprocess.Popen[bytes]]]]:
    cfg = FleetRunConfig.model_validate({
        "vehicles": 2, "companion": {"swarm": SWARM},
        "zenoh": {"topology": "router", "routers": 2, "base_port": ports.zenoh,
                  "keys": str(tmp_path / "keys")},
    })  # fmt: skip
    keys = keys_dir(cfg, tmp_path)
    procs: list[subprocess.Popen[bytes]] = []
    try:
        for k in range(2):
            log = open(tmp_path / f"router{k}.log", "wb")  # noqa: SIM115 (closed below)
            procs.append(subprocess.Popen([*ROUTER, *router_args(cfg, k, keys)[1:]], stdout=log,
                                          stderr=subprocess.STDOUT))  # fmt: skip
            log.close()
        for k, p in enumerate(procs):
            assert _listening(ports.zenoh + k, p), (tmp_path / f"router{k}.log").read_text()
        yield cfg, keys, procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait(10)


def _until(heard: Heard, since: float, publish: zenoh.Publisher, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        publish.put(b"x")
        if heard.since(since) >= 3:
            return True
        time.sleep(0.05)
    return False


def test_a_client_of_a_killed_router_hears_the_others_through_the_second(
    routers: tuple[FleetRunConfig, str, list[subprocess.Popen[bytes]]],
) -> None:
    cfg, keys, procs = routers
    zen = [cfg.companion_config(v, None, keys).zenoh for v in range(2)]
    assert zen[0].connect[0].endswith(f":{cfg.zenoh.base_port}")  # vehicle 0: router0 first
    assert zen[1].connect[0].endswith(f":{cfg.zenoh.base_port + 1}")  # vehicle 1: router1
    listener = zenoh.open(zenoh_config(zen[0], vehicle_cn(0), SWARM))
    talker = zenoh.open(zenoh_config(zen[1], vehicle_cn(1), SWARM))
    try:
        first = {str(z) for z in listener.info.routers_zid()}
        assert first.isdisjoint(str(z) for z in talker.info.routers_zid())  # one each
        heard = Heard()
        sub = listener.declare_subscriber(f"swarm/{SWARM}/state/*", heard)
        pub = talker.declare_publisher(f"swarm/{SWARM}/state/1")
        assert _until(heard, 0.0, pub), "not heard through the two meshed routers"
        procs[0].send_signal(signal.SIGKILL)
        procs[0].wait(10)
        killed = time.monotonic()
        assert _until(heard, killed, pub, timeout=15.0), "not heard after router0 was killed"
        assert procs[1].poll() is None
        now = {str(z) for z in listener.info.routers_zid()}
        assert now and now.isdisjoint(first)  # it moved to the other router
        sub.undeclare()
    finally:
        listener.close()
        talker.close()
