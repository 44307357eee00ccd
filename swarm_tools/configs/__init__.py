"""The example configs shipped with the package (``swarm config list|show|copy``).

In a wheel they are package data here (copied from the checkout's ``config/`` by
``setup.py``'s build step); in a checkout, ``config/`` itself is read.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent
_CHECKOUT = _HERE.parents[1] / "config"


def config_dir() -> Path:
    """Where the shipped configs are: this package's data, else the checkout's ``config/``."""
    return _HERE if any(_HERE.glob("*.yaml")) else _CHECKOUT


def names() -> list[str]:
    """Every shipped config's name (its file name without ``.yaml``), sorted."""
    return sorted(p.stem for p in config_dir().glob("*.yaml"))


def path_of(name: str) -> Path:
    """The file of config ``name`` (``fleet_demo`` or ``fleet_demo.yaml``); KeyError if none."""
    stem = name.removesuffix(".yaml")
    if stem not in names():
        raise KeyError(name)
    return config_dir() / f"{stem}.yaml"


def summary(name: str) -> str:
    """The first comment line of config ``name``, without its ``#``."""
    for line in path_of(name).read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
    return ""
