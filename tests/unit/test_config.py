"""Config errors name the file, the key and what was expected."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_common.config import ConfigError, load_model
from swarm_tools.formation_sim.config import FormationSimConfig


def _load(tmp_path: Path, text: str) -> FormationSimConfig:
    f = tmp_path / "exp.yaml"
    f.write_text(text)
    return load_model(f, FormationSimConfig)


def test_valid_file_loads(tmp_path: Path) -> None:
    cfg = _load(tmp_path, "n: 7\ndistributed: {radius: 20}\n")
    assert cfg.n == 7 and cfg.distributed.radius == 20


@pytest.mark.parametrize(
    ("text", "key", "need"),
    [
        ("n: 1\n", "n", "greater than or equal to 2"),
        ("distributed: {radius: -3}\n", "distributed.radius", "greater than 0"),
        ("distributed: {radius: .nan}\n", "distributed.radius", "a finite number"),
        ("distributed: {raduis: 3}\n", "distributed.raduis", "unknown key"),
        ("comms: {loss: 1.5}\n", "comms.loss", "less than 1"),
        ("missions: {a: {path: {kind: spiral}}}\n", "missions.a.path", "'line', 'sine'"),
        ("mode: fast\n", "mode", "'paper' or 'distributed'"),
    ],
)
def test_errors_name_file_key_and_expectation(
    tmp_path: Path, text: str, key: str, need: str
) -> None:
    with pytest.raises(ConfigError) as err:
        _load(tmp_path, text)
    message = str(err.value)
    assert str(tmp_path / "exp.yaml") in message
    assert f": {key}: " in message
    assert need in message


def test_yaml_syntax_error_gives_the_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"exp.yaml: line 3, column 1: valid YAML"):
        _load(tmp_path, "n: 3\nmissions: [a\n")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="a readable file"):
        load_model(tmp_path / "nope.yaml", FormationSimConfig)


def test_cross_field_check(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="guidance_rate"):
        _load(tmp_path, "dt: 2.0\n")


def test_fleet_size_is_bounded_by_mavlink_system_ids(tmp_path: Path) -> None:
    from sim_bridge.config import FleetConfig

    f = tmp_path / "fleet.yaml"
    f.write_text("vehicles: 300\n")
    with pytest.raises(ConfigError, match="vehicles: Input should be less than or equal to 244"):
        load_model(f, FleetConfig)


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[2] / "config").glob("*.yaml")))
def test_every_shipped_config_loads(path: Path) -> None:
    from companion.config import CompanionConfig
    from sim_bridge.config import FleetConfig
    from swarm_tools.fleet.config import FleetRunConfig

    model = {
        "formation": FormationSimConfig,
        "sim": FleetConfig,
        "fleet": FleetRunConfig,
        "companion": CompanionConfig,
    }
    kind = path.stem.split("_")[0]
    assert kind in model, f"{path.name}: name it formation_*, sim_*, fleet_* or companion*"
    load_model(path, model[kind])


def test_fleet_ports_may_not_overlap(tmp_path: Path) -> None:
    from sim_bridge.config import FleetConfig

    f = tmp_path / "sim.yaml"
    f.write_text("vehicles: 11\n")  # API ports 14540..14550 reach the GCS port 14550
    with pytest.raises(
        ConfigError, match=r"ports.api_remote 14540\.\.14550 overlaps ports.gcs_remote"
    ):
        load_model(f, FleetConfig)
    f.write_text("vehicles: 11\nports: {gcs_local: null}\n")
    assert load_model(f, FleetConfig).vehicles == 11


def test_fleet_ports_may_share_numbers_on_two_addresses() -> None:
    from sim_bridge.config import FleetConfig

    same = {"api_local": 24500, "api_remote": 24500, "gcs_local": 24750, "gcs_remote": 24999}
    cfg = FleetConfig(vehicles=244, ports={**same, "bind": "127.0.0.1", "host": "127.0.0.2"})
    assert cfg.ports.api_remote == cfg.ports.api_local
    for other in (
        {"bind": "127.0.0.1", "host": "127.0.0.1"},  # one address: the same sockets
        {"bind": "0.0.0.0", "host": "127.0.0.1"},  # a wildcard binds them all
        {"bind": "127.0.0.1", "host": "localhost"},  # a name may be the bound address
        {"bind": "127.0.0.1", "host": "127.0.0.2", "hosts": ["127.0.0.1"]},
    ):
        with pytest.raises(ValueError, match=r"ports.api_local 24500\.\.24743 overlaps"):
            FleetConfig(vehicles=244, ports={**same, **other})
    with pytest.raises(ValueError, match=r"api_local 24500\.\.24743 overlaps ports.gcs_local"):
        FleetConfig(vehicles=244, ports={**same, "gcs_local": 24600, "host": "127.0.0.2"})
