"""Who is who in a swarm: the certificate common names and where their files are.

Shared by the key maker (:mod:`swarm_tools.keys`) and the Zenoh security config
(:mod:`companion.bus.security`). Layout of a keys directory::

    KEYS/ca.pem, KEYS/ca.key          the swarm CA
    KEYS/<cn>.pem, KEYS/<cn>.key      a member's certificate and private key
    KEYS/vehicle<i>.mavlink.key       vehicle i's MAVLink 2 signing key (hex)
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

OPERATOR_CN = re.compile(r"^operator(-[a-z0-9_]+)?$")


def vehicle_cn(vehicle: int) -> str:
    return f"vehicle{vehicle}"


def operator_cn(name: str | None = None) -> str:
    """``operator`` or ``operator-<name>`` (lower-case letters, digits, underscore)."""
    cn = "operator" if not name else f"operator-{name}"
    if not OPERATOR_CN.match(cn):
        raise ValueError(f"bad operator name {name!r}: lower-case letters, digits, _ only")
    return cn


def router_cn(router: int) -> str:
    return f"router{router}"


@dataclass(frozen=True)
class Identity:
    """Where one member's credentials are: certificate, private key, and the swarm CA."""

    common_name: str
    cert: Path
    key: Path
    ca: Path


def identity(keys_dir: str | Path, common_name: str) -> Identity:
    """The paths of ``common_name``'s credentials in ``keys_dir`` (they may not exist yet)."""
    d = Path(keys_dir)
    return Identity(common_name, d / f"{common_name}.pem", d / f"{common_name}.key", d / "ca.pem")


def mavlink_key_path(keys_dir: str | Path, vehicle: int) -> Path:
    return Path(keys_dir) / f"{vehicle_cn(vehicle)}.mavlink.key"
