"""The Zenoh config ``swarm router`` opens: lease and dial timeout as asked."""

from __future__ import annotations

import argparse
import json

import pytest

from companion.bus.security import ZenohSecurity
from swarm_tools.router import add_arguments, router_config


def test_the_generated_config_carries_the_lease_and_the_dial_timeout() -> None:
    c = router_config(
        ["tcp/10.77.0.121:7447"], ["tcp/10.77.0.122:7447"], ZenohSecurity(mode="plain"),
        "alpha", 0, lease_ms=2000, open_timeout_ms=1500,
    )  # fmt: skip
    assert json.loads(c.get_json("mode")) == "router"
    assert json.loads(c.get_json("transport/link/tx/lease")) == 2000
    assert json.loads(c.get_json("transport/unicast/open_timeout")) == 1500
    assert json.loads(c.get_json("connect/endpoints")) == ["tcp/10.77.0.122:7447"]


def test_the_cli_defaults_are_zenohs_and_bad_values_are_refused() -> None:
    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(["--listen", "tcp/127.0.0.1:7447", "--insecure"])
    assert (args.lease_ms, args.open_timeout_ms) == (10000, 10000)
    given = p.parse_args(["--listen", "x", "--insecure", "--open-timeout-ms", "2000"])
    assert given.open_timeout_ms == 2000
    with pytest.raises(SystemExit):
        p.parse_args(["--listen", "x", "--insecure", "--open-timeout-ms", "100"])


def test_the_router_turns_zenohs_linger_off_unless_told_not_to() -> None:
    p = argparse.ArgumentParser()
    add_arguments(p)
    base = ["--listen", "x", "--insecure"]
    assert p.parse_args(base).linger_guard_ms == 200
    assert p.parse_args([*base, "--linger-guard-ms", "0"]).linger_guard_ms == 0
    with pytest.raises(SystemExit):
        p.parse_args([*base, "--linger-guard-ms", "-1"])
