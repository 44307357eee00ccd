"""Real Zenoh sessions on loopback with mutual TLS and access control: who may say what.

Every session carries the rules of :mod:`companion.bus.security`; the node that receives
is the one whose rules are under test. A forbidden put is sent *before* an allowed one on
the same link, so once the allowed one is heard the forbidden one would have been too.
"""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from companion.bus.security import ZenohSecurity, apply, secure, security_entries
from swarm_tools.keys import ensure_keys
from tests.integration.ports import PortBlock

pytestmark = pytest.mark.integration

SWARM = "sectest"
P = f"swarm/{SWARM}"
ROSTER = [0, 1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


def base_config(mode: str, listen: list[str], connect: list[str]) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(connect))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/unicast/open_timeout", "3000")
    return c


def secure_config(
    sec: ZenohSecurity,
    cn: str,
    *,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    mode: str = "peer",
) -> zenoh.Config:
    c = base_config(mode, listen or [], connect or [])
    apply(c, security_entries(sec, cn, SWARM))
    return c


class Inbox:
    """Keys (and kinds) heard by callbacks; callbacks only append under a lock."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.items: list[tuple[str, str]] = []

    def __call__(self, sample: Any) -> None:
        with self._lock:
            self.items.append((str(sample.key_expr), str(sample.kind)))

    def heard(self) -> set[str]:
        with self._lock:
            return {k for k, _ in self.items}

    def wait(
        self, key: str, timeout: float = 8.0, resend: Callable[[], None] | None = None
    ) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if key in self.heard():
                return True
            if resend is not None:
                resend()
            time.sleep(0.05)
        return key in self.heard()


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("keys") / "keys"
    ensure_keys(d, SWARM, [0, 1, 7], ["operator"], [0])
    return d


@pytest.fixture
def sec(keys: Path) -> ZenohSecurity:
    return ZenohSecurity(mode="tls", keys=str(keys), roster=ROSTER, routers=[0])


@contextlib.contextmanager
def sessions() -> Iterator[list[zenoh.Session]]:
    opened: list[zenoh.Session] = []
    try:
        yield opened
    finally:
        for s in reversed(opened):
            s.close()


class Vehicle0:
    """The receiving node: vehicle 0's declarations, as the companion bus makes them."""

    def __init__(self, session: zenoh.Session, token: bool = True) -> None:
        self.inbox = Inbox()
        self.alive = Inbox()
        self.handles = [
            session.declare_subscriber(f"{P}/state/*", self.inbox),
            session.declare_subscriber(f"{P}/urgent/*", self.inbox),
            session.declare_subscriber(f"{P}/cmd", self.inbox),
            session.declare_subscriber(f"{P}/cmd/0", self.inbox),
            session.liveliness().declare_subscriber(f"{P}/alive/*", self.alive, history=True),
        ]
        self.token = session.liveliness().declare_token(f"{P}/alive/0") if token else None


def test_two_vehicles_exchange_states(sec: ZenohSecurity) -> None:
    # built as the bus builds it (tcp endpoints), then made secure: tls/ on an IP address
    port = free_port()
    c0 = base_config("peer", [f"tcp/127.0.0.1:{port}"], [])
    c1 = base_config("peer", [], [f"tcp/127.0.0.1:{port}"])
    assert secure(c0, sec, "vehicle0", SWARM) and secure(c1, sec, "vehicle1", SWARM)
    with sessions() as opened:
        s0 = zenoh.open(c0)
        opened.append(s0)
        s1 = zenoh.open(c1)
        opened.append(s1)
        in0, in1 = Inbox(), Inbox()
        subs = [
            s0.declare_subscriber(f"{P}/state/*", in0),
            s1.declare_subscriber(f"{P}/state/*", in1),
        ]
        assert in0.wait(f"{P}/state/1", resend=lambda: s1.put(f"{P}/state/1", b"s1"))
        assert in1.wait(f"{P}/state/0", resend=lambda: s0.put(f"{P}/state/0", b"s0"))
        assert subs


@pytest.mark.parametrize("how", ["plain-tcp", "tls-no-client-cert", "foreign-ca"])
def test_no_swarm_certificate_no_session(sec: ZenohSecurity, tmp_path: Path, how: str) -> None:
    port = free_port()
    with sessions() as opened:
        s0 = zenoh.open(secure_config(sec, "vehicle0", listen=[f"tls/localhost:{port}"]))
        opened.append(s0)
        v0 = Vehicle0(s0)
        if how == "plain-tcp":
            stranger = base_config("client", [], [f"tcp/127.0.0.1:{port}"])
        elif how == "tls-no-client-cert":
            stranger = base_config("client", [], [f"tls/localhost:{port}"])
            ca = str(Path(str(sec.keys)) / "ca.pem")
            stranger.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(ca))
        else:  # a certificate with a vehicle's name, from a CA that is not the swarm's
            other = tmp_path / "other"
            ensure_keys(other, SWARM, [1])
            forged = ZenohSecurity(mode="tls", keys=str(other), roster=ROSTER)
            stranger = secure_config(
                forged, "vehicle1", connect=[f"tls/localhost:{port}"], mode="client"
            )
        with pytest.raises(zenoh.ZError):
            opened.append(zenoh.open(stranger))
        # The same stranger as a peer opens (it keeps retrying) but nothing it says arrives.
        stranger.insert_json5("mode", '"peer"')
        intruder = zenoh.open(stranger)
        opened.append(intruder)
        intruder_tok = intruder.liveliness().declare_token(f"{P}/alive/1")
        for _ in range(20):
            intruder.put(f"{P}/cmd", b'{"cmd": "hold"}')
            intruder.put(f"{P}/state/1", b"fake")
            time.sleep(0.05)
        assert v0.inbox.heard() == set() and f"{P}/alive/1" not in v0.alive.heard()
        assert intruder_tok is not None


def test_vehicle_says_only_its_own(sec: ZenohSecurity) -> None:
    ep0, ep_op = f"tls/localhost:{free_port()}", f"tls/localhost:{free_port()}"
    with sessions() as opened:
        s0 = zenoh.open(secure_config(sec, "vehicle0", listen=[ep0]))
        opened.append(s0)
        v0 = Vehicle0(s0, token=False)
        op = zenoh.open(secure_config(sec, "operator", listen=[ep_op]))
        opened.append(op)
        status = Inbox()
        op_sub = op.declare_subscriber(f"{P}/status/*", status)
        s1 = zenoh.open(secure_config(sec, "vehicle1", connect=[ep0, ep_op]))
        opened.append(s1)
        forged_tok = s1.liveliness().declare_token(f"{P}/alive/0")
        own_tok = s1.liveliness().declare_token(f"{P}/alive/1")

        def say() -> None:
            for key in ("state/0", "urgent/0", "status/0", "cmd", "cmd/0", "cmd/1", "state/*",
                        "*"):  # fmt: skip
                s1.put(f"{P}/{key}", b"forged")
            s1.put("swarm/*/cmd", b'{"cmd": "hold"}')  # the wildcard that once held 5 of 5
            s1.put(f"{P}/state/1", b"own")
            s1.put(f"{P}/urgent/1", b"own")
            s1.put(f"{P}/status/1", b"own")

        assert v0.inbox.wait(f"{P}/state/1", resend=say)
        assert v0.inbox.wait(f"{P}/urgent/1", resend=say)
        assert status.wait(f"{P}/status/1", resend=say)
        assert v0.alive.wait(f"{P}/alive/1")
        time.sleep(0.3)
        assert v0.inbox.heard() == {f"{P}/state/1", f"{P}/urgent/1"}
        assert status.heard() == {f"{P}/status/1"}
        assert v0.alive.heard() == {f"{P}/alive/1"}
        assert forged_tok is not None and own_tok is not None and op_sub is not None


def test_vehicle_outside_the_roster_is_not_heard(sec: ZenohSecurity) -> None:
    ep = f"tls/localhost:{free_port()}"
    with sessions() as opened:
        s0 = zenoh.open(secure_config(sec, "vehicle0", listen=[ep]))
        opened.append(s0)
        v0 = Vehicle0(s0)
        s1 = zenoh.open(secure_config(sec, "vehicle1", connect=[ep]))
        opened.append(s1)
        s7 = zenoh.open(secure_config(sec, "vehicle7", connect=[ep]))
        opened.append(s7)
        tok7 = s7.liveliness().declare_token(f"{P}/alive/7")

        def say() -> None:
            s7.put(f"{P}/state/7", b"x")
            s1.put(f"{P}/state/1", b"own")

        assert v0.inbox.wait(f"{P}/state/1", resend=say)
        time.sleep(0.3)
        assert f"{P}/state/7" not in v0.inbox.heard()
        assert f"{P}/alive/7" not in v0.alive.heard()
        assert tok7 is not None


def test_operator_command_is_delivered(sec: ZenohSecurity) -> None:
    ep = f"tls/localhost:{free_port()}"
    with sessions() as opened:
        s0 = zenoh.open(secure_config(sec, "vehicle0", listen=[ep]))
        opened.append(s0)
        v0 = Vehicle0(s0)
        op = zenoh.open(secure_config(sec, "operator", connect=[ep]))
        opened.append(op)
        status, alive = Inbox(), Inbox()
        op_sub = op.declare_subscriber(f"{P}/status/*", status)
        op_live = op.liveliness().declare_subscriber(f"{P}/alive/*", alive, history=True)
        assert alive.wait(f"{P}/alive/0") and op_live is not None
        assert v0.inbox.wait(f"{P}/cmd", resend=lambda: op.put(f"{P}/cmd", b'{"cmd":"hold"}'))
        assert v0.inbox.wait(f"{P}/cmd/0", resend=lambda: op.put(f"{P}/cmd/0", b"{}"))
        assert status.wait(f"{P}/status/0", resend=lambda: s0.put(f"{P}/status/0", b"{}"))
        assert op_sub is not None


def test_router_enforces_for_its_clients(sec: ZenohSecurity) -> None:
    ep = f"tls/localhost:{free_port()}"
    with sessions() as opened:
        router = zenoh.open(secure_config(sec, "router0", listen=[ep], mode="router"))
        opened.append(router)
        c0 = zenoh.open(secure_config(sec, "vehicle0", connect=[ep], mode="client"))
        opened.append(c0)
        v0 = Vehicle0(c0)
        c1 = zenoh.open(secure_config(sec, "vehicle1", connect=[ep], mode="client"))
        opened.append(c1)
        in1 = Inbox()
        c1_subs = [
            c1.declare_subscriber(f"{P}/cmd", in1),
            c1.declare_subscriber(f"{P}/state/*", in1),
        ]
        c1_tok = c1.liveliness().declare_token(f"{P}/alive/0")
        op = zenoh.open(secure_config(sec, "operator", connect=[ep], mode="client"))
        opened.append(op)

        def say() -> None:
            c1.put(f"{P}/state/0", b"forged")
            c1.put(f"{P}/cmd", b"forged")
            c1.put(f"{P}/state/1", b"own")

        assert v0.inbox.wait(f"{P}/state/1", resend=say)
        assert in1.wait(f"{P}/state/0", resend=lambda: c0.put(f"{P}/state/0", b"own"))
        v0.inbox.items.clear()
        say()
        assert v0.inbox.wait(f"{P}/state/1")
        time.sleep(0.3)
        assert v0.inbox.heard() == {f"{P}/state/1"}
        assert [k for k in v0.alive.items if k[0] == f"{P}/alive/0"] == [
            (f"{P}/alive/0", "SampleKind.PUT")
        ]
        assert v0.inbox.wait(f"{P}/cmd", resend=lambda: op.put(f"{P}/cmd", b'{"cmd":"hold"}'))
        assert in1.wait(f"{P}/cmd")
        assert c1_subs and c1_tok is not None


def test_vehicle_shares_only_its_own_sensed_obstacles(sec: ZenohSecurity, ports: PortBlock) -> None:
    """``sensed/<j>`` follows the states' model: vehicle 1 is heard on its own key only."""
    ep0 = f"tls/localhost:{ports.zenoh}"
    with sessions() as opened:
        s0 = zenoh.open(secure_config(sec, "vehicle0", listen=[ep0]))
        opened.append(s0)
        heard = Inbox()
        sub = s0.declare_subscriber(f"{P}/sensed/*", heard)
        s1 = zenoh.open(secure_config(sec, "vehicle1", connect=[ep0]))
        opened.append(s1)

        def say() -> None:
            s1.put(f"{P}/sensed/0", b"forged")
            s1.put(f"{P}/sensed/1", b"own")

        assert heard.wait(f"{P}/sensed/1", resend=say)
        time.sleep(0.3)
        assert heard.heard() == {f"{P}/sensed/1"} and sub is not None
