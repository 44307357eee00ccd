"""``swarm``'s conventions: -v/-q and log levels, one-line errors, the shipped configs."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from companion.config import CompanionConfig
from swarm_common.config import ConfigError, model_from_mapping
from swarm_common.logs import effective_level
from swarm_tools import configs
from swarm_tools.cli import COMMANDS, _parser, main

ROOT = Path(__file__).resolve().parents[2]


def _swarm(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``swarm ARGS`` in this process: (exit status, stdout, stderr)."""
    try:
        code = main(list(args))
    except SystemExit as done:  # argparse's own errors
        code = int(done.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_levels_move_with_v_and_q_and_stay_in_range() -> None:
    assert effective_level("info") == "info"
    assert effective_level("info", verbose=1) == "debug"
    assert effective_level("info", verbose=3) == "debug"
    assert effective_level("info", quiet=1) == "warning"
    assert effective_level("warning", quiet=5) == "error"
    assert effective_level("error", verbose=2) == "info"


def test_every_command_takes_v_and_q() -> None:
    p = _parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == {name for name, _, _ in COMMANDS}
    for name, parser in sub.choices.items():
        flags = {s for a in parser._actions for s in a.option_strings}
        assert {"-v", "-q", "--verbose", "--quiet"} <= flags, name


def test_log_level_is_validated_like_any_key() -> None:
    with pytest.raises(ConfigError, match="log_level"):
        model_from_mapping({"log_level": "loud"}, CompanionConfig, "x.yaml")
    assert (
        model_from_mapping({"log_level": "debug"}, CompanionConfig, "x.yaml").log_level == "debug"
    )


@pytest.mark.parametrize("vehicles", ["0", "11", "-3", "ten"])
def test_fleet_vehicle_count_errors_are_one_line(
    vehicles: str, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = str(ROOT / "config" / "fleet_demo.yaml")
    code, _, err = _swarm(capsys, "fleet", "--config", cfg, "--vehicles", vehicles)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and "{" not in lines[-1], err
    assert "vehicles" in lines[-1] or "ports" in lines[-1], err
    assert len(lines[-1]) < 300, err  # the last line is the error; no config dump


def test_shipped_configs_are_listed_shown_and_copied(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    names = configs.names()
    assert {"fleet_demo", "companion", "sim_px4", "formation_demo"} <= set(names)
    code, out, _ = _swarm(capsys, "config", "list")
    assert code == 0 and {line.split()[0] for line in out.splitlines()} == set(names)
    code, shown, _ = _swarm(capsys, "config", "show", "fleet_demo")
    assert code == 0 and shown == (ROOT / "config" / "fleet_demo.yaml").read_text()
    dest = tmp_path / "mine.yaml"
    code, _, err = _swarm(capsys, "config", "copy", "fleet_demo.yaml", str(dest))
    assert code == 0 and dest.read_text() == shown, err
    code, _, err = _swarm(capsys, "config", "copy", "fleet_demo", str(dest))
    assert code == 2 and "exists" in err
    assert _swarm(capsys, "config", "copy", "fleet_demo", str(tmp_path))[0] == 0
    assert (tmp_path / "fleet_demo.yaml").read_text() == shown
    code, _, err = _swarm(capsys, "config", "show", "nope")
    assert code == 2 and "fleet_demo" in err and len(err.splitlines()) == 1
