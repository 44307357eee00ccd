"""The ``zenoh.gossip`` setting reaches the Zenoh config; the heal benchmark's pure rules."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from companion.bus.security import ZenohSecurity
from companion.bus.zenoh_bus import zenoh_config
from companion.config import ZenohConfig
from swarm_tools.bench import heal_rules as rules

PLAIN = ZenohSecurity(mode="plain")


def _gossip(setting: str) -> dict[str, object]:
    c = zenoh_config(ZenohConfig(gossip=setting, security=PLAIN), "vehicle0", "alpha")  # type: ignore[arg-type]
    out: dict[str, object] = json.loads(c.get_json("scouting/gossip"))
    return out


def test_gossip_off_disables_zenoh_gossip() -> None:
    assert _gossip("off")["enabled"] is False


def test_gossip_on_is_zenohs_default_autoconnect() -> None:
    g = _gossip("on")
    assert g["enabled"] is True
    assert g["autoconnect"] is None  # Zenoh's own default: dial every peer learnt of


def test_gossip_routers_dials_only_routers_learnt_of() -> None:
    g = _gossip("routers")
    assert g["enabled"] is True
    assert g["autoconnect"] == {"router": [], "peer": ["router"]}


def test_gossip_default_and_bad_values() -> None:
    assert ZenohConfig().gossip == "routers"
    assert _gossip(ZenohConfig().gossip)["autoconnect"] == {"router": [], "peer": ["router"]}
    with pytest.raises(ValidationError):
        ZenohConfig(gossip="sometimes")  # type: ignore[arg-type]


def test_the_fleets_companions_get_the_default_gossip() -> None:
    from swarm_tools.fleet.config import FleetRunConfig

    cfg = FleetRunConfig.model_validate({"vehicles": 3})
    for i in range(3):
        assert cfg.companion_config(i, None).zenoh.gossip == "routers"


def test_halves_and_cross_pairs() -> None:
    assert rules.halves(5) == ([0, 1], [2, 3, 4])
    pairs = rules.cross_pairs(4)
    assert sorted(pairs) == [(0, 2), (0, 3), (1, 2), (1, 3), (2, 0), (2, 1), (3, 0), (3, 1)]
    assert len(rules.all_pairs(4)) == 12


def test_a_pair_resumes_only_after_the_heal() -> None:
    rep = {"last": {"2": 110.0}, "resumed": {"2": 104.5}, "alive": [2], "peers": ["z2"]}
    assert rules.resumed_after(rep, 2, 104.0) == pytest.approx(0.5)
    assert rules.resumed_after(rep, 2, 105.0) is None  # resumed before the heal: not back
    assert rules.resumed_after(rep, 3, 100.0) is None
    assert rules.flowing(rep, 2, 110.4) and not rules.flowing(rep, 2, 111.0)


def test_an_unrecovered_pair_is_described_side_by_side() -> None:
    reps = {
        0: {"last": {"1": 99.0}, "alive": [], "peers": []},
        1: {"last": {"0": 100.0}, "alive": [0], "peers": ["z0"]},
    }
    d = rules.describe((0, 1), reps, {0: "z0", 1: "z1"}, 100.2)
    assert d == {
        "pair": "0<-1", "i_hears_j": False, "j_hears_i": True,
        "i_sees_j_token": False, "j_sees_i_token": True,
        "i_has_transport_to_j": False, "j_has_transport_to_i": True,
    }  # fmt: skip


def test_summary_counts_splits_and_one_sided_pairs() -> None:
    ok = rules.Cycle("off", 10.0, 0, {(0, 1): 0.2, (1, 0): 0.4})
    bad = rules.Cycle(
        "off", 10.0, 1, {(0, 1): None, (1, 0): 0.3},
        [{"pair": "0<-1", "i_hears_j": False, "j_hears_i": True}],
    )  # fmt: skip
    assert not ok.split and bad.split
    (row,) = rules.summary([ok, bad])
    assert row["cycles"] == 2 and row["splits"] == 1
    assert row["pairs_lost"] == 1 and row["one_sided"] == 1
    assert row["recovery_max_s"] == pytest.approx(0.4)
    table = rules.markdown([row])
    assert "| off | 10 | 2 | 1 | 1 | 1 | 0.3 | 0.4 | 0 |" in table
    assert bad.to_json()["recovery"] == {"0<-1": None, "1<-0": 0.3}


def test_links_are_told_apart_by_who_dialed_them() -> None:
    ss = (
        "0 0 10.77.0.1:23001 10.77.0.2:41942\n"  # 1 dialed 0 (0's listening port)
        "0 0 10.77.0.1:45130 10.77.0.2:23002\n"  # 0 dialed 1
        "0 0 10.77.0.1:45131 10.77.0.9:23009\n"  # not a host of the bed
    )
    addrs = {"10.77.0.1": 0, "10.77.0.2": 1}
    assert rules.dials(ss, "10.77.0.1", 23001, addrs) == {(0, 1)}
    assert rules.mutual({(0, 1), (1, 0), (2, 0)}) == [(0, 1)]


def test_loopback_links_are_told_apart_by_their_process() -> None:
    ss = (
        '0 0 127.0.0.1:51000 127.0.0.1:23400 users:(("python",pid=11,fd=9))\n'  # 1 dialed 0
        '0 0 127.0.0.1:23400 127.0.0.1:51000 users:(("python",pid=10,fd=9))\n'  # 0's end
        '0 0 127.0.0.1:51001 127.0.0.1:23401 users:(("python",pid=10,fd=10))\n'  # 0 dialed 1
        '0 0 127.0.0.1:51002 127.0.0.1:23401 users:(("python",pid=99,fd=3))\n'  # a stranger
    )
    dialed = rules.loopback_dials(ss, {10: 0, 11: 1}, {23400: 0, 23401: 1})
    assert dialed == {(1, 0), (0, 1)}
    assert rules.mutual(dialed) == [(0, 1)]
