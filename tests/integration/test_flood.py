"""Bounded work under flood: a stranger's malformed payloads never slow a companion's loop.

The short version of ``swarm_tools.bench.flood`` (which holds the strict numbers: ≥ 19 Hz,
no tick longer than two periods). Timed assertions flake on a shared machine, so this one
counts ticks in the flood's window with a margin that holds on a loaded 2-core machine.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import zenoh

from companion.bus import codec
from companion.bus.codec import StateMsg
from companion.bus.security import ZenohSecurity
from companion.bus.vocabulary import SwarmKeys, encode_command
from companion.bus.zenoh_bus import MAX_COMMANDS_PER_TAKE, MAX_PRESENCE, SwarmBus, zenoh_config
from companion.config import ZenohConfig
from companion.mission.states import Command
from swarm_tools.bench.flood import RATE_HZ, Ports, run
from tests.integration.ports import PortBlock

pytestmark = pytest.mark.integration

PLAIN = ZenohSecurity(mode="plain")  # the flood must reach the decoders


def test_a_flood_of_malformed_payloads_keeps_every_loop_at_its_rate(
    tmp_path: Path, ports: PortBlock
) -> None:
    links = Ports(ports.api_local, ports.api_remote, ports.zenoh)
    result = run("plain", 3, 30_000, 20_000.0, links, tmp_path,
                 ready=("climb", "form", "transit"), altitude=3.0, timeout=40.0)  # fmt: skip
    flooder = result["flooder"]
    assert sum(flooder["sent"].values()) == 30_000
    window = flooder["t1"] - flooder["t0"]
    for c in result["companions"]:
        # The flood reached the decoder: each kind was refused, with its reason.
        assert {
            "reject_size", "reject_oversize", "reject_non_finite", "reject_id_mismatch",
            "reject_key", "reject_command", "reject_command_expired",
        } <= set(c["rejects"]), c  # fmt: skip
        # The loop ran all through the flood, never frozen. How fast it kept its rate is the
        # benchmark's (python -m swarm_tools.bench.flood: 19 Hz, no late tick); here the
        # machine may be loaded many times over, so only a stop would fail: fewer than a third
        # of the ticks, or a 2 s gap (before the bounds, one take of the flood took 580 ms and
        # the queue grew without limit).
        assert c["ticks"] >= RATE_HZ * window / 3, (c, window)
        assert c["max_gap_ms"] < 2000.0, c
    assert all(s in ("climb", "form", "transit") for s in result["states_after"]), result


def test_the_bus_bounds_what_its_callbacks_keep_between_two_takes(ports: PortBlock) -> None:
    """Commands and presence heard between two ticks are capped where they are heard; garbage
    after a sender's state on its key does not hide the state."""
    port = ports.zenoh
    keys = SwarmKeys("floodbus")
    cfg = ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"], security=PLAIN)
    bus = SwarmBus(cfg, "floodbus", 0)
    stranger = zenoh.open(
        zenoh_config(ZenohConfig(connect=[f"tcp/127.0.0.1:{port}"], security=PLAIN), "x", "s")
    )
    try:
        tokens = [stranger.liveliness().declare_token(keys.alive(1))]
        deadline = time.monotonic() + 10.0
        while 1 not in bus.take().alive:  # the stranger's link is up
            assert time.monotonic() < deadline
            time.sleep(0.05)
        n_cmd, n_tok = 50 * MAX_COMMANDS_PER_TAKE, MAX_PRESENCE + 100
        for k in range(n_cmd):
            stranger.put(keys.cmd(), encode_command(Command.HOLD, f"c{k}", 5.0))
        tokens += [stranger.liveliness().declare_token(keys.alive(100 + k)) for k in range(n_tok)]
        unkept = 2 + n_tok - MAX_PRESENCE  # the bus's own token and vehicle 1 count too
        heard = {"alive": 0, "commands": 0, "dropped": 0, "unkept": 0}
        time.sleep(1.0)  # all of it arrives between two takes
        deadline = time.monotonic() + 10.0
        while heard["commands"] + heard["dropped"] < n_cmd or heard["unkept"] < unkept:
            assert time.monotonic() < deadline, heard
            inbox = bus.take()
            assert len(inbox.commands) <= MAX_COMMANDS_PER_TAKE
            assert len(inbox.alive) <= MAX_PRESENCE
            heard["alive"] = max(heard["alive"], len(inbox.alive))
            heard["commands"] += len(inbox.commands)
            heard["dropped"] += inbox.rejects["reject_excess_commands"]
            heard["unkept"] += inbox.rejects["reject_excess_presence"]
            time.sleep(0.05)
        assert heard["alive"] == MAX_PRESENCE and heard["unkept"] == unkept, heard
        # All came before the first take: one take's worth kept (a little more if a loaded
        # machine spread the arrivals over two or three), the rest counted.
        assert heard["commands"] + heard["dropped"] == n_cmd, heard
        assert heard["commands"] <= 3 * MAX_COMMANDS_PER_TAKE, heard
        # Garbage after a sender's state on its key does not hide that state.
        real = StateMsg(1, 5, 1, 0.0, (0.0, 0.0, -8.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, 0)
        stranger.put(keys.state(1), codec.encode(real))
        for k in range(100):
            stranger.put(keys.state(1), bytes([k]) * (codec.SIZE if k % 2 else 2000))
        time.sleep(0.5)
        inbox = bus.take()
        assert [m.vehicle for m in inbox.states] == [1], inbox.rejects
        assert inbox.rejects["reject_version"] + inbox.rejects["reject_oversize"] == 100
        for tok in tokens:
            tok.undeclare()
    finally:
        stranger.close()
        bus.close()
