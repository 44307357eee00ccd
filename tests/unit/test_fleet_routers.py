"""Several Zenoh routers in a fleet file: the layout, each companion's endpoints, the
routers' own arguments, the keys and the checks of a bad file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from swarm_common.config import ConfigError, load_model
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.flight import Flight, router_args

HOSTS = ["10.77.0.121", "10.77.0.122", "10.77.0.123"]


def _cfg(**zenoh: Any) -> FleetRunConfig:
    return FleetRunConfig.model_validate(
        {"vehicles": 4, "zenoh": {"topology": "router", "base_port": 9000, **zenoh}}
    )


def test_each_companion_knows_every_router_starting_with_its_own() -> None:
    cfg = _cfg(routers=3, router_hosts=HOSTS)
    firsts = []
    for v in range(4):
        zen = cfg.companion_config(v, None).zenoh
        assert zen.mode == "client" and zen.listen == []
        assert sorted(zen.connect) == sorted(f"tcp/{h}:{9000 + k}" for k, h in enumerate(HOSTS))
        firsts.append(zen.connect[0])
    assert firsts == [f"tcp/{HOSTS[v % 3]}:{9000 + v % 3}" for v in range(4)]  # spread
    assert cfg.observer_endpoints() == [f"tcp/{h}:{9000 + k}" for k, h in enumerate(HOSTS)]


def test_routers_are_meshed_and_allowed_to_route_in_tls_mode() -> None:
    cfg = _cfg(routers=3, router_hosts=HOSTS)
    args = router_args(cfg, 1, "/k")
    assert args[:3] == ["router", "--listen", f"tcp/{HOSTS[1]}:9001"]
    connects = [args[i + 1] for i, a in enumerate(args) if a == "--connect"]
    assert connects == [f"tcp/{HOSTS[0]}:9000", f"tcp/{HOSTS[2]}:9002"]
    assert args[args.index("--routers") + 1] == "3" and args[args.index("--router-id") + 1] == "1"
    assert args[args.index("--keys") + 1] == "/k"
    sec = cfg.security("/k").model_dump()
    assert sec["routers"] == [0, 1, 2] and sec["mode"] == "tls"
    for v in range(4):  # every companion admits every router on its links
        assert cfg.companion_config(v, None, "/k").zenoh.security.routers == [0, 1, 2]
    assert cfg.zenoh.router_names() == ["router0", "router1", "router2"]
    assert set(HOSTS) <= set(cfg.zenoh.all_hosts())  # the certificates name them


def test_one_router_is_as_before() -> None:
    cfg = _cfg()
    assert cfg.zenoh.router_names() == ["router"]
    assert cfg.companion_config(2, None).zenoh.connect == ["tcp/127.0.0.1:9000"]
    assert "--connect" not in router_args(cfg, 0, "/k")
    assert [p for p in cfg.bound_ports() if p[0] == "tcp"] == [
        ("tcp", "127.0.0.1", 9000, "Zenoh router")
    ]


def test_every_router_port_is_listed_and_a_peer_mesh_has_none() -> None:
    tcp = [p for p in _cfg(routers=2).bound_ports() if p[0] == "tcp"]
    assert tcp == [("tcp", "127.0.0.1", 9000, "Zenoh router0"),
                   ("tcp", "127.0.0.1", 9001, "Zenoh router1")]  # fmt: skip
    peer = FleetRunConfig.model_validate({"vehicles": 2})
    assert peer.zenoh.router_ids() == [] and peer.zenoh.router_names() == []


@pytest.mark.parametrize(
    ("zenoh", "key", "words"),
    [
        ({"topology": "router", "routers": 0}, "zenoh.routers", "greater than or equal to 1"),
        ({"topology": "router", "routers": 8}, "zenoh.routers", "less than or equal to 7"),
        ({"topology": "peer", "routers": 2}, "zenoh", "for topology: router"),
        ({"topology": "router", "routers": 2, "router_hosts": ["10.0.0.1"]}, "zenoh",
         "1 entries for 2 routers"),
    ],
)  # fmt: skip
def test_a_bad_router_layout_names_file_key_and_expectation(
    tmp_path: Path, zenoh: dict[str, Any], key: str, words: str
) -> None:
    f = tmp_path / "fleet.yaml"
    f.write_text(yaml.safe_dump({"vehicles": 2, "zenoh": zenoh}))
    with pytest.raises(ConfigError) as err:
        load_model(f, FleetRunConfig)
    text = str(err.value)
    assert str(f) in text and key in text and words in text, text


def test_with_several_routers_a_dead_endpoint_is_given_up_within_one_lease() -> None:
    assert _cfg(routers=2).companion_config(0, None).zenoh.open_timeout_ms == 2000
    assert _cfg().companion_config(0, None).zenoh.open_timeout_ms == 10000  # Zenoh's default
    for given, used in ((1000, 1000), (5000, 2000)):
        own = FleetRunConfig.model_validate({
            "vehicles": 2, "zenoh": {"topology": "router", "routers": 2},
            "companion": {"zenoh": {"open_timeout_ms": given}},
        })  # fmt: skip
        again = FleetRunConfig.model_validate(own.model_dump())  # as the test bed rebuilds it
        assert again.companion_config(1, None).zenoh.open_timeout_ms == used


def test_one_of_several_routers_ending_in_flight_is_survived_the_last_is_not(
    tmp_path: Path,
) -> None:
    said: list[str] = []
    flight = Flight(_cfg(routers=2), tmp_path, lambda s, e, r: None, said.append)
    assert flight._router_lost("router1", -9, 1.0)
    assert flight._router_lost("router1", -9, 2.0)  # seen again: still survived, said once
    assert said == ["fleet: router1 ended in flight (killed by SIGKILL (-9)); "
                    "the swarm goes on through router0"]  # fmt: skip
    assert not flight._router_lost("router0", 1, 3.0)  # none left: fatal
    only = Flight(_cfg(), tmp_path / "one", lambda s, e, r: None)
    assert not only._router_lost("router", 1, 1.0)


def test_routers_redial_a_lost_router_within_one_lease() -> None:
    """The routers dial a lost router as short as the companions do (not Zenoh's 10 s)."""
    args = router_args(_cfg(routers=2), 0, "/k")
    assert args[args.index("--open-timeout-ms") + 1] == "2000"
    assert args[args.index("--lease-ms") + 1] == "2000"
    one = router_args(_cfg(), 0, "/k")
    assert one[one.index("--open-timeout-ms") + 1] == "10000"  # dials nobody: as before


def test_every_router_the_fleet_starts_turns_zenohs_linger_off() -> None:
    """A link to a lost router's host must close at once (the ~11 s split of issue 12 (c))."""
    for cfg in (_cfg(routers=2), _cfg()):
        args = router_args(cfg, 0, "/k")
        assert int(args[args.index("--linger-guard-ms") + 1]) > 0
