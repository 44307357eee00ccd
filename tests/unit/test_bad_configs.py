"""Bad config files give a short ConfigError naming file and key, never a traceback.

A table of malformed files across the four kinds (companion, simulator, fleet, formation
experiment): NaN and infinities in every numeric kind, wrong types, unknown keys, values
out of physical range, cross-field contradictions, and hostile YAML (alias bombs, deep
nesting, bad bytes). A few run through ``swarm`` as real processes.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pydantic import BaseModel

from companion.config import CompanionConfig
from sim_bridge.config import FleetConfig
from sim_bridge.param_ranges import RANGES
from swarm_common.config import MAX_FILE_BYTES, ConfigError, load_model
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.formation_sim.config import FormationSimConfig

ROOT = Path(__file__).parents[2]
MODELS: dict[str, type[BaseModel]] = {
    "companion": CompanionConfig,
    "sim": FleetConfig,
    "fleet": FleetRunConfig,
    "formation": FormationSimConfig,
}

# (kind, file text, text the message must hold where it names the key)
CASES: list[tuple[str, str, str]] = [
    # companion: NaN/inf in every section, ranges, types, unknown keys, cross-field
    ("companion", "rate_hz: .nan\n", "rate_hz"),
    ("sim", "vehicles: 2\nfaults:\n  - {vehicle: 9, kind: reboot, at: 1}\n", "faults: vehicle 9"),
    ("companion", "rate_hz: .inf\n", "rate_hz"),
    ("companion", "rate_hz: fast\n", "rate_hz"),
    ("companion", "publish_repeat: twice\n", "publish_repeat"),
    ("companion", "autopilot: {position_rate_hz: 0}\n", "autopilot.position_rate_hz"),
    ("companion", "autopilot: {position_rate_hz: 500}\n", "autopilot.position_rate_hz"),
    ("companion", "formation_altitude: -.inf\n", "formation_altitude"),
    ("companion", "climb_speed: .nan\n", "climb_speed"),
    ("companion", "stale_after: 0\n", "stale_after"),
    ("companion", "auto_start: maybe\n", "auto_start"),
    ("companion", "swarm: 'a b'\n", "swarm"),
    ("companion", "raduis: 3\n", "raduis"),
    ("companion", "origin: {lat: .nan}\n", "origin.lat"),
    ("companion", "origin: {lat: 91}\n", "origin.lat"),
    ("companion", "origin: {lon: -181}\n", "origin.lon"),
    ("companion", "origin: {alt: .inf}\n", "origin.alt"),
    ("companion", "law: {radius: .nan}\n", "law.radius"),
    ("companion", "law: {v_max: .inf}\n", "law.v_max"),
    ("companion", "law: {a_max: .nan}\n", "law.a_max"),
    ("companion", "law: {safety_distance: -1}\n", "law.safety_distance"),
    ("companion", "law: {mode: paper}\n", "law.mode"),
    ("companion", "mission: {transit_speed: .nan}\n", "mission.transit_speed"),
    ("companion", "mission: {path: {kind: line, start: [.nan, 0]}}\n", "mission.path.line.start"),
    ("companion", "mission: {path: {kind: line, end: [1e9, 0]}}\n", "mission.path.line.end"),
    ("companion", "mission: {path: {kind: line, spacing: 0.00001}}\n", "mission.path"),
    (
        "companion",
        "mission: {path: {kind: sine, amplitude: .inf}}\n",
        "mission.path.sine.amplitude",
    ),
    (
        "companion",
        "mission: {path: {kind: waypoints, points: []}}\n",
        "mission.path.waypoints.points",
    ),
    ("companion", "mission: {path: {kind: waypoints, points: [[0, .nan]]}}\n", "mission.path"),
    ("companion", "mission: {sensing: {range: .nan}}\n", "mission.sensing.range"),
    ("companion", "mission: {sensing: {range: .inf}}\n", "mission.sensing.range"),
    ("companion", "mission: {sensing: {range: 0}}\n", "mission.sensing.range"),
    ("companion", "mission: {sensing: {rnage: 5}}\n", "mission.sensing.rnage"),
    (
        "companion",
        "mission: {obstacles: [{kind: circle, centre: [9, 9], radius: 2, sensed: true}]}\n",
        "mission.sensing",
    ),
    (
        "companion",
        "mission: {obstacles: [{kind: circle, centre: [9, 9], radius: 2, sensed: maybe}]}\n",
        "sensed",
    ),
    ("companion", "safety: {geofence: {centre: [.nan, 0], radius: 100}}\n", "safety.geofence"),
    ("companion", "safety: {geofence: {centre: [0, 0], radius: .inf}}\n", "geofence.radius"),
    ("companion", "safety: {geofence: {min_alt: 50, max_alt: 10}}\n", "min_alt"),
    ("companion", "safety: {geofence: {min_alt: .nan}}\n", "safety.geofence.min_alt"),
    ("companion", "safety: {geofence: {min_alt: -1.0e+9}}\n", "safety.geofence.min_alt"),
    ("companion", "safety: {geofence: {max_alt: 1.0e+6}}\n", "safety.geofence.max_alt"),
    ("companion", "safety: {geofence: {polygon: [[0, 0], [1, 1], [2, 2]]}}\n", "area"),
    ("companion", "safety: {max_speed_xy: .nan}\n", "safety.max_speed_xy"),
    ("companion", "safety: {max_accel: 0}\n", "safety.max_accel"),
    ("companion", "autopilot: {command_timeout: .nan}\n", "autopilot.command_timeout"),
    ("companion", "autopilot: {system_id: 256}\n", "autopilot.system_id"),
    ("companion", "autopilot: {component_id: 0}\n", "autopilot.component_id"),
    ("companion", "zenoh: {lease_ms: 10}\n", "zenoh.lease_ms"),
    ("companion", "zenoh: {listen: ['localhost:7447']}\n", "zenoh.listen"),
    ("companion", "formation_altitude: 500\n", "formation_altitude"),
    ("companion", "mission: {transit_speed: 6}\n", "transit_speed"),
    (
        "companion",
        "safety: {geofence: {centre: [0, 0], radius: 50}}\n"
        "mission: {path: {kind: line, start: [0, 0], end: [500, 0]}}\n",
        "geofence.radius",
    ),
    # simulator: the fleet file of `swarm sim`
    ("sim", "vehicles: 0\n", "vehicles"),
    ("sim", "vehicles: 245\n", "vehicles"),
    ("sim", "vehicles: 2.5\n", "vehicles"),
    ("sim", "physics_rate: .nan\n", "physics_rate"),
    ("sim", "speed: .inf\n", "speed"),
    ("sim", "ready_after: -1\n", "ready_after"),
    ("sim", "reboot_time: .nan\n", "reboot_time"),
    ("sim", "params: {COM_OF_LOSS_T: .nan}\n", "params.COM_OF_LOSS_T"),
    ("sim", "params: {COM_OF_LOSS_T: .inf}\n", "params.COM_OF_LOSS_T"),
    ("sim", "params: {COM_OF_LOSS_T: -1}\n", "COM_OF_LOSS_T"),
    ("sim", "params: {COM_OF_LOSS_T: soon}\n", "params.COM_OF_LOSS_T"),
    ("sim", "params: {COM_OBL_RC_ACT: 2.5}\n", "COM_OBL_RC_ACT"),
    ("sim", "params: {COM_OBL_RC_ACT: 9}\n", "COM_OBL_RC_ACT"),
    ("sim", "params: {COM_OF_LOS_T: 1}\n", "COM_OF_LOS_T"),
    ("sim", "ports: {api_local: 0}\n", "ports.api_local"),
    ("sim", "ports: {api_remote: 70000}\n", "ports.api_remote"),
    ("sim", "vehicles: 10\nports: {api_local: 65530}\n", "ports.api_local"),
    ("sim", "ports: {host: ''}\n", "ports.host"),
    ("sim", "homes: {spacing: .nan}\n", "homes.spacing"),
    ("sim", "homes: {layout: hexagon}\n", "homes.layout"),
    ("sim", "homes: {size: 1e308}\n", "homes.size"),  # once an OverflowError, a traceback
    ("sim", "homes: {seed: -1}\n", "homes.seed"),
    ("sim", "vehicles: 9\nhomes: {layout: random_box, size: 2, min_spacing: 5}\n", "homes"),
    ("sim", "origin: {lat: .nan}\n", "origin.lat"),
    ("sim", "origin: {alt: 10000}\n", "origin.alt"),
    ("sim", "faults: [{vehicle: 0, kind: gps_loss, at: .nan}]\n", "faults[0].at"),
    ("sim", "faults: [{vehicle: 0, kind: gps_loss, duration: .inf}]\n", "faults[0].duration"),
    ("sim", "faults: [{vehicle: 0, kind: link_loss, value: 1.5}]\n", "faults[0]"),
    ("sim", "faults: [{vehicle: 0, kind: meteor}]\n", "faults[0].kind"),
    ("sim", "vehicles: 2\nfaults: [{vehicle: 5, kind: gps_loss}]\n", "faults"),
    ("sim", "personas: {-1: ardupilot}\n", "personas"),
    ("sim", "noise_pos: .nan\n", "noise_pos"),
    ("sim", "max_speed_xy: -.inf\n", "max_speed_xy"),
    ("sim", "tap: {capacity: -1}\n", "tap.capacity"),
    ("sim", "control_port: 0\n", "control_port"),
    ("sim", "seed: -3\n", "seed"),
    # fleet: the file of `swarm fleet` (simulator + companion template + layout)
    ("fleet", "vehicles: 0\n", "vehicles"),
    ("fleet", "vehicles: .nan\n", "vehicles"),
    ("fleet", "vehicles: 11\n", "ports.api_remote"),
    ("fleet", "ready_timeout: .inf\n", "ready_timeout"),
    ("fleet", "time_limit: .nan\n", "time_limit"),
    ("fleet", "record_rate: .nan\n", "record_rate"),
    ("fleet", "linger: -1\n", "linger"),
    ("fleet", "name: ../x\n", "name"),
    ("fleet", "zenoh: {base_port: 80}\n", "zenoh.base_port"),
    ("fleet", "zenoh: {topology: mesh}\n", "zenoh.topology"),
    ("fleet", "companion: {rate_hz: .nan}\n", "companion.rate_hz"),
    ("fleet", "companion: {safety: {geofence: {centre: [.nan, 0], radius: 9}}}\n", "centre"),
    ("fleet", "sim: {params: {COM_OF_LOSS_T: .nan}}\n", "sim.params.COM_OF_LOSS_T"),
    ("fleet", "sim: {faults: [{vehicle: 12, kind: gps_loss}]}\n", "vehicle 12"),
    ("fleet", "thresholds: {formed_gap_cv: .nan}\n", "thresholds.formed_gap_cv"),
    ("fleet", "thresholds: {dwell: 0}\n", "thresholds.dwell"),
    # formation: the experiment file of `swarm formation`
    ("formation", "dt: .nan\n", "dt"),
    ("formation", "n: 1\n", "n"),
    ("formation", "n: .inf\n", "n"),
    ("formation", "seeds: 0\n", "seeds"),
    ("formation", "max_time: .inf\n", "max_time"),
    ("formation", "dt: 0.0001\nmax_time: 100000\n", "max_time"),
    ("formation", "n: 2000\n", "start"),
    ("formation", "vehicle_tau: .nan\n", "vehicle_tau"),
    ("formation", "vehicle_a_max: -.inf\n", "vehicle_a_max"),
    ("formation", "comms: {loss: .nan}\n", "comms.loss"),
    ("formation", "comms: {delay: -1}\n", "comms.delay"),
    ("formation", "comms: {update_rate: .inf}\n", "comms.update_rate"),
    ("formation", "comms: {publish_every: 0}\n", "comms.publish_every"),
    ("formation", "comms: {publish_every: 1.5}\n", "comms.publish_every"),
    ("formation", "comms: {update_rate: 10, publish_every: 4, stale_after: 1}\n", "comms"),
    ("formation", "comms: {publish_every: 2}\n", "comms.publish_every 2"),
    ("formation", "comms: {publish_repeat: [1]}\n", "comms.publish_repeat"),
    ("formation", "start: {size: .nan}\n", "start.size"),
    ("formation", "start: {size: 1e308}\n", "start.size"),  # once an OverflowError
    ("formation", "start: {offset: [.inf, 0]}\n", "start.offset"),
    ("formation", "start: {offset: [1e9, 0]}\n", "start.offset"),
    ("formation", "removals: [{vehicle: 0, at: .nan}]\n", "removals[0].at"),
    ("formation", "removals: [{vehicle: 99, at: 1}]\n", "removals"),
    ("formation", "paper: {repulsion_constant: .nan}\n", "paper.repulsion_constant"),
    ("formation", "distributed: {hysteresis_release: 1.5}\n", "distributed.hysteresis_release"),
    ("formation", "distributed: {guidance_rate: .nan}\n", "distributed.guidance_rate"),
    ("formation", "missions: {'../evil': {}}\n", "missions"),
    ("formation", "missions: {}\n", "missions"),
    ("formation", "thresholds: {formed_radius_rms: .nan}\n", "thresholds.formed_radius_rms"),
    ("formation", "mode: 3\n", "mode"),
    ("formation", "seed: -1\n", "seed"),
    # hostile or broken YAML (the key is where the file breaks)
    ("formation", "", "(top level)"),
    ("formation", "# nothing but a comment\n", "(top level)"),
    ("formation", "- 1\n- 2\n", "(top level)"),
    ("formation", "just a string\n", "(top level)"),
    ("formation", "n: 3\nn: 4\n", "line 2"),
    ("formation", "a: &a [*a]\n", "line 1"),
    ("formation", "n: !!python/object/apply:os.system [ls]\n", "line 1"),
    ("formation", "n: " + "9" * 5000 + "\n", "(file)"),
    ("formation", "n: 3\nmissions: [a\n", "line 3"),
    ("formation", "n: 3\x07\n", "line 1"),
    ("formation", "x: " + "[" * 5000 + "]" * 5000 + "\n", "line 1"),
    ("formation", "".join("  " * i + f"k{i}:\n" for i in range(100)), "line 64"),
]


def _write(tmp_path: Path, kind: str, data: str | bytes) -> Path:
    f = tmp_path / f"{kind}_bad.yaml"
    if isinstance(data, bytes):
        f.write_bytes(data)
    else:
        f.write_text(data, encoding="utf-8")
    return f


def _error(path: Path, kind: str) -> str:
    with pytest.raises(ConfigError) as err:
        load_model(path, MODELS[kind])
    return str(err.value)


def _check(message: str, path: Path, key: str) -> None:
    assert str(path) in message
    assert key in message, message
    assert "Traceback" not in message
    assert len(message) < 400, message  # one short line: never a whole mapping
    assert "{'" not in message, message
    assert "Value error" not in message, message  # pydantic's prefix, not the reader's words


@pytest.mark.parametrize(("kind", "text", "key"), CASES, ids=range(len(CASES)))
def test_bad_config_is_a_short_error_naming_file_and_key(
    tmp_path: Path, kind: str, text: str, key: str
) -> None:
    path = _write(tmp_path, kind, text)
    _check(_error(path, kind), path, key)


def test_there_are_enough_cases() -> None:
    assert len(CASES) >= 60
    assert {kind for kind, _, _ in CASES} == set(MODELS)


def _alias_bomb() -> str:
    """ "Billion laughs": nine levels of nine aliases, 9⁹ strings once expanded, ~1 KB."""
    text = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    prev = "a"
    for name in "bcdefghi":
        text += f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]\n"
        prev = name
    return text


def test_alias_bomb_fails_fast_with_a_small_message(tmp_path: Path) -> None:
    bomb = _alias_bomb()
    assert len(bomb) < 1200
    path = _write(tmp_path, "formation", bomb)
    started = time.perf_counter()
    message = _error(path, "formation")
    assert time.perf_counter() - started < 0.5
    _check(message, path, "aliases expanded")


def test_aliases_within_bounds_still_work(tmp_path: Path) -> None:
    text = "base: &law {radius: 30, comm_range: 300}\n"
    path = _write(tmp_path, "formation", text)
    assert "base" in _error(path, "formation")  # an unknown key, but the alias was read
    path.write_text("distributed: &law {radius: 30}\npaper: {<<: *law, v_max: 4}\n")
    cfg = load_model(path, FormationSimConfig)
    assert cfg.distributed.radius == 30 and cfg.paper.radius == 30 and cfg.paper.v_max == 4


def test_non_utf8_names_the_byte(tmp_path: Path) -> None:
    path = _write(tmp_path, "formation", b"n: 3\nmode: \xff\xfe\n")
    _check(_error(path, "formation"), path, "byte 11 (line 2)")


def test_nul_byte(tmp_path: Path) -> None:
    path = _write(tmp_path, "formation", b"n: 3\x00\n")
    _check(_error(path, "formation"), path, "line 1")


def test_huge_file_is_refused_unparsed(tmp_path: Path) -> None:
    path = _write(tmp_path, "formation", b"# padding\n" * (MAX_FILE_BYTES // 10 + 1))
    started = time.perf_counter()
    message = _error(path, "formation")
    assert time.perf_counter() - started < 0.5
    _check(message, path, "(file)")


def test_missing_file_and_folder(tmp_path: Path) -> None:
    _check(_error(tmp_path / "none.yaml", "sim"), tmp_path / "none.yaml", "(file)")
    _check(_error(tmp_path, "sim"), tmp_path, "(file)")


def test_long_values_and_keys_are_cut(tmp_path: Path) -> None:
    path = _write(tmp_path, "companion", f"swarm: '{'x y' * 5000}'\n{'k' * 900}: 1\n")
    message = _error(path, "companion")
    assert "swarm" in message and "unknown key" in message
    assert all(len(line) < 400 for line in message.splitlines()), message


def test_many_problems_are_capped(tmp_path: Path) -> None:
    path = _write(tmp_path, "formation", "".join(f"bad{i}: 1\n" for i in range(500)))
    message = _error(path, "formation")
    assert len(message.splitlines()) <= 22 and "480 more problems" in message


def test_parameter_table_covers_every_persona_parameter() -> None:
    from sim_bridge.personas.ardupilot import ArduPilot
    from sim_bridge.personas.px4 import PX4

    assert set(RANGES) == set(PX4.params) | set(ArduPilot.params)
    for name, param in {**PX4.params, **ArduPilot.params}.items():
        r = RANGES[name]
        assert r.low <= param.default <= r.high, name


def _swarm(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "swarm_tools.cli", *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


def _assert_exit_2(run: subprocess.CompletedProcess[str], *names: str) -> None:
    assert run.returncode == 2, (run.returncode, run.stderr)
    assert "Traceback" not in run.stderr, run.stderr
    assert len(run.stderr) < 800, run.stderr
    assert "{'" not in run.stderr, run.stderr
    for name in names:
        assert name in run.stderr, run.stderr


@pytest.mark.parametrize(
    ("command", "text", "key"),
    [
        ("formation", "distributed: {radius: .nan}\n", "distributed.radius"),
        ("sim", "params: {COM_OF_LOSS_T: .nan}\n", "params.COM_OF_LOSS_T"),
        ("fleet", "companion: {safety: {geofence: {centre: [.nan, 0], radius: 5}}}\n", "centre"),
        (
            "companion",
            "mission: {path: {kind: line, start: [.nan, 0]}}\n",
            "mission.path.line.start",
        ),
        ("formation", _alias_bomb(), "aliases expanded"),
    ],
)
def test_cli_bad_file_exits_2_naming_file_and_key(
    tmp_path: Path, command: str, text: str, key: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    extra = {
        "formation": ["--out", "out"],
        "fleet": ["--out", "out"],
        "companion": ["--vehicle-id", "0"],
        "sim": [],
    }[command]
    _assert_exit_2(_swarm(tmp_path, command, "--config", str(path), *extra), str(path), key)


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (
            ["fleet", "--config", str(ROOT / "config/fleet_demo.yaml"), "--vehicles", "0"],
            ["vehicles"],
        ),
        (
            ["fleet", "--config", str(ROOT / "config/fleet_demo.yaml"), "--vehicles", "11"],
            ["11 vehicles"],
        ),
        (
            [
                "formation",
                "--config",
                str(ROOT / "config/formation_demo.yaml"),
                "--n",
                "0",
                "--out",
                "o",
            ],
            ["n"],
        ),
        (["sim", "--speed", "nan"], ["speed"]),
        (["companion", "--vehicle-id", "-1"], ["--vehicle-id"]),
        (["monitor", "--rate", "inf", "--once"], ["--rate"]),
    ],
)
def test_cli_bad_values_exit_2(tmp_path: Path, args: list[str], names: list[str]) -> None:
    run = _swarm(tmp_path, *args)
    _assert_exit_2(run, *names)
    lines = [ln for ln in run.stderr.splitlines() if ln and not ln.startswith(("usage:", " "))]
    assert len(lines) == 1, run.stderr  # one line of error (argparse adds its usage)


def test_a_tiny_home_spacing_is_valid_not_an_overflow(tmp_path: Path) -> None:
    """``min_spacing`` 1e-300 once overflowed the packing check (an OverflowError, a
    traceback): it is a valid, if odd, layout."""
    path = tmp_path / "sim.yaml"
    path.write_text("vehicles: 3\nhomes: {layout: random_box, size: 10, min_spacing: 1e-300}\n")
    assert load_model(path, FleetConfig).homes.min_spacing == 1e-300
