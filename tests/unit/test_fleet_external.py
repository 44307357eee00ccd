"""External autopilots in the fleet file; ``swarm companion --system-id``, ``--mavlink``'s help."""

from __future__ import annotations

import argparse
from typing import Any

import pytest
from pydantic import ValidationError

from companion.cli import add_arguments, config_from_args
from swarm_tools.fleet.config import FleetRunConfig, listened_port

URLS = ["udpin:127.0.0.1:15001", "tcp:10.0.0.2:5760", "udpout:10.0.0.3:14550"]


def _fleet(**over: Any) -> FleetRunConfig:
    data: dict[str, Any] = {"vehicles": 3, "autopilots": "external", "mavlink_signing": False}
    return FleetRunConfig.model_validate({**data, **over})


def test_external_urls_and_ids_reach_each_companion() -> None:
    cfg = _fleet(urls=URLS, system_ids=[11, 12, 13])
    for i in range(3):
        ap = cfg.companion_config(i, None).autopilot
        assert (ap.url, ap.system_id) == (URLS[i], 11 + i)


def test_external_keeps_the_template_url_and_id() -> None:
    comp = {"autopilot": {"url": "tcp:192.168.1.7:5760", "system_id": 42}}
    cfg = _fleet(vehicles=1, companion=comp)
    ap = cfg.companion_config(0, None).autopilot
    assert (ap.url, ap.system_id) == ("tcp:192.168.1.7:5760", 42)
    ids = _fleet(urls=URLS)  # no system_ids: the companion's own default (vehicle id + 1)
    assert [ids.companion_config(i, None).autopilot.system_id for i in range(3)] == [None] * 3


def test_the_simulator_still_overwrites_when_it_is_ours() -> None:
    cfg = FleetRunConfig.model_validate(
        {"vehicles": 2, "companion": {"autopilot": {"url": "tcp:1.2.3.4:5760"}}}
    )
    ap = cfg.companion_config(1, None).autopilot
    assert (ap.url, ap.system_id) == ("udpin:127.0.0.1:14541", 2)


@pytest.mark.parametrize(
    ("over", "words"),
    [
        ({"urls": URLS[:2]}, "urls has 2 entries for 3 vehicles"),
        ({"urls": URLS, "system_ids": [1, 2]}, "system_ids has 2 entries"),
        ({}, "needs urls, one each"),
        ({"urls": URLS, "system_ids": [1, 2, 1]}, "system_ids repeat one"),
        ({"autopilots": "sim", "urls": URLS}, "for autopilots: external"),
        ({"urls": URLS, "system_ids": [0, 1, 2]}, "greater than or equal to 1"),
        ({"autopilots": "real"}, "'sim' or 'external'"),
    ],
)
def test_bad_external_lists_are_refused(over: dict[str, Any], words: str) -> None:
    with pytest.raises(ValidationError, match=words):
        _fleet(**over)


def test_external_binds_only_the_companions_ports() -> None:
    cfg = _fleet(urls=URLS, zenoh={"base_port": 7600})
    ports = cfg.bound_ports()
    assert not [p for p in ports if "simulator" in p[3]]
    mav = [p for p in ports if "MAVLink" in p[3]]
    assert mav == [("udp", "127.0.0.1", 15001, "companion0 MAVLink")]  # tcp, udpout: none
    assert [p[2] for p in ports if "Zenoh" in p[3]] == [7601, 7602, 7603]


def test_listened_port() -> None:
    assert listened_port("udpin:0.0.0.0:14540") == ("0.0.0.0", 14540)
    assert listened_port("udp:127.0.0.1:14550") == ("127.0.0.1", 14550)
    for url in ("udpout:1.2.3.4:14550", "tcp:1.2.3.4:5760", "/dev/ttyACM0", "udpin:x"):
        assert listened_port(url) is None


def _companion_args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(["--vehicle-id", "2", *argv])


def test_companion_system_id_flag(tmp_path: Any) -> None:
    assert config_from_args(_companion_args("--system-id", "77")).autopilot.system_id == 77
    assert config_from_args(_companion_args()).autopilot.system_id is None
    f = tmp_path / "c.yaml"
    f.write_text("autopilot: {url: 'tcp:10.0.0.9:5760', system_id: 5}\n")
    cfg = config_from_args(_companion_args("--config", str(f)))
    assert (cfg.autopilot.url, cfg.autopilot.system_id) == ("tcp:10.0.0.9:5760", 5)
    cfg = config_from_args(_companion_args("--config", str(f), "--system-id", "6"))
    assert cfg.autopilot.system_id == 6
    with pytest.raises(SystemExit):
        _companion_args("--system-id", "256")


def test_mavlink_help_names_the_config_default() -> None:
    p = argparse.ArgumentParser()
    add_arguments(p)
    text = " ".join(p.format_help().split())
    assert "the config's autopilot.url with --config" in text


def test_each_companion_keeps_its_state_in_the_run_unless_the_template_names_a_folder() -> None:
    fleet = FleetRunConfig.model_validate({"vehicles": 2})
    assert fleet.companion_config(1, None, state_dir="/run/x/v1").state_dir == "/run/x/v1"
    assert fleet.companion_config(1, None).state_dir is None  # the companion's default
    named = FleetRunConfig.model_validate({"vehicles": 2, "companion": {"state_dir": "/s/v{id}"}})
    assert named.companion_config(1, None, state_dir="/run/x/v1").state_dir == "/s/v{id}"
