"""``publish_every: auto``, the default: the largest N with states at most 0.1 s apart at
the companion's rate (2 at 20 Hz, 1 at 10 Hz, 5 at 50 Hz); an explicit N wider than that
is allowed and warned of once at start."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import pytest

from companion.cli import config_from_args
from companion.config import CompanionConfig
from companion.publish_rule import auto_publish_every, resolve_publish_every, spacing_warning
from swarm_common.config import ConfigError, load_model
from swarm_tools.formation_sim.config import FormationSimConfig
from tests.unit.companion_fakes import FakeBus, companion
from tests.unit.test_companion_tick import _tick


@pytest.mark.parametrize(
    ("rate_hz", "every"),
    [(5.0, 1), (9.99, 1), (10.0, 1), (19.99, 1), (20.0, 2), (1 / 0.05, 2), (29.99, 2),
     (30.0, 3), (50.0, 5), (1 / 0.02, 5), (70.0, 7), (100.0, 10), (250.0, 10), (1.0, 1)],
)  # fmt: skip
def test_auto_is_the_largest_n_with_states_at_most_a_tenth_of_a_second_apart(
    rate_hz: float, every: int
) -> None:
    assert auto_publish_every(rate_hz) == every


def test_auto_never_loses_a_whole_step_to_float_rounding() -> None:
    """At every whole rate the boundary (N periods exactly 0.1 s: 2 at 20 Hz, 3 at 30 Hz,
    where 0.1 × 30 is 3.0000000000000004) counts as within, from the rate or from a rate
    recomputed from its period; a strict or ceiling test would give one fewer."""
    for rate in range(5, 101):
        assert auto_publish_every(float(rate)) == max(rate // 10, 1), rate
        assert auto_publish_every(1.0 / (1.0 / rate)) == max(rate // 10, 1), rate


def test_auto_sends_closer_when_receivers_drop_a_silent_sender_sooner() -> None:
    # Three states in a row must fit in stale_after (the explicit check's rule).
    assert auto_publish_every(20.0, stale_after=1.0) == 2
    assert auto_publish_every(20.0, stale_after=0.2) == 1  # 3 × 0.1 s > 0.2 s
    assert auto_publish_every(50.0, stale_after=0.25) == 4  # 3 × 4 × 0.02 s = 0.24 s
    assert resolve_publish_every("auto", 50.0, 1.0) == 5
    assert resolve_publish_every(4, 50.0, 1.0) == 4  # explicit: as written


def test_the_companion_defaults_to_auto_resolved_at_its_rate() -> None:
    assert CompanionConfig().publish_every == "auto"
    assert CompanionConfig().publish_every_n == 2  # 20 Hz
    assert CompanionConfig(rate_hz=10.0).publish_every_n == 1
    assert CompanionConfig(rate_hz=50.0).publish_every_n == 5
    assert CompanionConfig(rate_hz=20.0, stale_after=0.2).publish_every_n == 1
    assert CompanionConfig(publish_every=1).publish_every_n == 1
    assert CompanionConfig(publish_every=4).publish_every_n == 4


@pytest.mark.parametrize("bad", ["0", "11", "1.5", "often", "true", "[2]", "''"])
def test_a_bad_value_names_the_file_the_key_and_what_is_expected(tmp_path: Path, bad: str) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(f"publish_every: {bad}\n")
    with pytest.raises(ConfigError) as err:
        load_model(path, CompanionConfig)
    assert str(err.value).startswith(
        f"invalid config: {path}: publish_every: an integer 1..10 or auto (got "
    ), str(err.value)


def test_auto_survives_the_command_lines_second_validation(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("rate_hz: 50\n")
    args = argparse.Namespace(
        config=str(path), vehicle_id=3, mavlink=None, system_id=None, zenoh_listen=None,
        zenoh_connect=None, auto_start=False, tick_log=None, tlog=None, keys=None,
        vehicles=None,
    )  # fmt: skip
    cfg = config_from_args(args)
    assert (cfg.publish_every, cfg.publish_every_n) == ("auto", 5)


def test_the_daemon_publishes_every_second_tick_of_a_steady_vehicle_by_default() -> None:
    c = companion(CompanionConfig())
    for _ in range(30):
        _tick(c)
    assert isinstance(c.bus, FakeBus)
    assert c.publish_every == 2
    assert 15 <= len(c.bus.states) <= 17  # every second, and each change of state at once
    assert [m.seq for m in c.bus.states] == list(range(1, len(c.bus.states) + 1))


def test_only_an_explicit_value_wider_than_auto_is_warned_of_naming_the_measured_figure() -> None:
    assert spacing_warning("auto", 20.0) is None
    assert spacing_warning(2, 20.0) is None  # 0.1 s
    assert spacing_warning(1, 5.0) is None  # 0.2 s, but nothing closer is possible
    assert spacing_warning(5, 50.0) is None
    wide = spacing_warning(4, 20.0)
    assert wide is not None and "0.2 s apart" in wide and "0.84" in wide
    assert spacing_warning(2, 10.0) is not None
    assert spacing_warning(3, 20.0) is not None  # 0.15 s


@pytest.mark.parametrize(("setting", "warned"), [("auto", False), (2, False), (4, True)])
def test_the_daemon_says_once_at_start_how_often_it_publishes(
    caplog: pytest.LogCaptureFixture, setting: int | str, warned: bool
) -> None:
    c = companion(CompanionConfig.model_validate({"publish_every": setting}))
    with caplog.at_level(logging.INFO, logger="companion"):
        c._announce()
    infos = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    n = 4 if setting == 4 else 2
    assert infos == [
        f"vehicle 0: our state every {n} ticks at 20 Hz ({n / 20:g} s apart; "
        f"publish_every {setting})"
    ]
    assert len(warnings) == int(warned)
    assert all("0.84" in w for w in warnings)


def test_the_offline_simulator_keeps_every_update_by_default_and_resolves_auto() -> None:
    """Its seeded suites set publish_every explicitly; its default stays 1 (every update),
    so no run that leaves it unset moves."""
    assert FormationSimConfig(dt=0.05).publish_every_n == 1
    auto = {"publish_every": "auto", "stale_after": 1.0}
    assert FormationSimConfig(dt=0.05, comms=auto).publish_every_n == 2
    assert FormationSimConfig(dt=0.05, comms={**auto, "update_rate": 10.0}).publish_every_n == 1
    assert FormationSimConfig(dt=0.02, comms=auto).publish_every_n == 5
    assert FormationSimConfig(dt=1.0, comms={"publish_every": "auto"}).publish_every_n == 1
