"""Fleet files for the end-to-end tests: one small simulated mission, each test stating only
what it changes (a deep merge onto :data:`BASE`), on the test's own block of ports."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from tests.integration.ports import PortBlock

BASE: dict[str, Any] = {
    "vehicles": 4,
    "persona": "px4",
    "sim": {"homes": {"layout": "grid", "spacing": 6}, "ready_after": 1},
    "companion": {
        "formation_altitude": 5,
        "climb_speed": 2.5,
        "law": {"radius": 10, "comm_range": 100, "v_max": 4, "a_max": 3, "safety_distance": 3},
        "mission": {
            "path": {"kind": "line", "start": [3, 3], "end": [33, 3], "spacing": 10},
            "transit_speed": 2.0,
        },
        "safety": {"max_speed_xy": 5, "safety_distance": 3},
    },
    "zenoh": {"topology": "peer"},
    "time_limit": 90,
    "linger": 1,
    "animation": False,
}

DROP = object()
"""A change that removes its key from the fleet file."""


def merged(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``changes`` merged in, mapping by mapping; a :data:`DROP` removes the key."""
    out = copy.deepcopy(base)
    for key, value in changes.items():
        if value is DROP:
            out.pop(key, None)
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def fleet_file(tmp_path: Path, ports: PortBlock, name: str, **changes: Any) -> Path:
    """Write ``<tmp_path>/fleet_<name>.yaml``: :data:`BASE` with ``changes``, the simulator's
    links and Zenoh on ``ports``, keys under ``tmp_path``, swarm ``<name><block base>``."""
    own = {
        "name": name,
        "sim": {
            "ports": {
                "api_local": ports.api_local,
                "api_remote": ports.api_remote,
                "gcs_local": None,
            }
        },
        "companion": {"swarm": f"{name}{ports.base}"},
        "zenoh": {"base_port": ports.zenoh, "keys": str(tmp_path / "keys")},
    }
    cfg = merged(merged(BASE, own), changes)
    path = tmp_path / f"fleet_{name}.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path
