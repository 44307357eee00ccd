"""``swarm keys``: the swarm's own certificate authority and every member's credentials.

Layout of the keys directory (mode 0700; every ``*.key`` file mode 0600)::

    KEYS/ca.pem                 the swarm CA certificate (ECDSA P-256, self-signed)
    KEYS/ca.key                 its private key (PKCS#8 PEM); only ``swarm keys`` needs it
    KEYS/vehicle3.pem           vehicle 3's certificate, CN ``vehicle3``, signed by the CA
    KEYS/vehicle3.key           its private key
    KEYS/vehicle3.mavlink.key   vehicle 3's MAVLink 2 signing key: 32 random bytes, hex
    KEYS/operator.pem, .key     an operator station, CN ``operator`` (or ``operator-<name>``)
    KEYS/router0.pem, .key      a Zenoh router, CN ``router0``

Leaf certificates are good for TLS server and client authentication (Zenoh's mutual TLS
uses the same pair to listen and to connect) and name ``DNS:localhost``, ``IP:127.0.0.1``
and every ``--host``. The common name is the identity Zenoh's access control matches
(``cert_common_names``). All cryptography is the ``cryptography`` package's.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import os
import re
import secrets
import sys
from collections.abc import Sequence
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarm_common.identities import (
    OPERATOR_CN,
    Identity,
    identity,
    mavlink_key_path,
    operator_cn,
    router_cn,
    vehicle_cn,
)

CA_DAYS = 3650
LEAF_DAYS = 825
DEFAULT_HOSTS = ("localhost", "127.0.0.1")
_SWARM = re.compile(r"^[A-Za-z0-9_-]+$")


class KeysError(Exception):
    """A keys directory that cannot be used as asked (existing CA, another swarm's CA...)."""


def read_mavlink_key(keys_dir: str | Path, vehicle: int) -> bytes:
    """Vehicle ``vehicle``'s 32-byte MAVLink 2 signing key."""
    key = bytes.fromhex(mavlink_key_path(keys_dir, vehicle).read_text().strip())
    if len(key) != 32:
        raise KeysError(f"{mavlink_key_path(keys_dir, vehicle)}: not a 32-byte key")
    return key


# --- files -------------------------------------------------------------------------------


def _prepare_dir(keys_dir: Path) -> None:
    keys_dir.mkdir(parents=True, exist_ok=True)
    os.chmod(keys_dir, 0o700)


def _write(path: Path, data: bytes, mode: int) -> None:
    """Write through a temporary file created with ``mode`` (a key is never world-readable,
    not even for a moment), then rename over ``path``."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.unlink(missing_ok=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    try:
        os.write(fd, data)
    finally:
        os.close(fd)
    os.chmod(tmp, mode)
    os.replace(tmp, path)


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    pem = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    _write(path, pem, 0o600)


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    _write(path, cert.public_bytes(serialization.Encoding.PEM), 0o644)


def _load_ca(keys_dir: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    cert = x509.load_pem_x509_certificate((keys_dir / "ca.pem").read_bytes())
    key = serialization.load_pem_private_key((keys_dir / "ca.key").read_bytes(), password=None)
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise KeysError(f"{keys_dir / 'ca.key'}: not an EC key")
    return cert, key


def ca_swarm(keys_dir: str | Path) -> str:
    """The swarm name recorded in the CA certificate (its organisation)."""
    cert = x509.load_pem_x509_certificate((Path(keys_dir) / "ca.pem").read_bytes())
    names = cert.subject.get_attributes_for_oid(NameOID.ORGANIZATION_NAME)
    return str(names[0].value) if names else ""


# --- certificates ----------------------------------------------------------------------


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _key_usage(*, ca: bool) -> x509.KeyUsage:
    """Signatures (TLS handshakes); for the CA also certificates and revocation lists."""
    flags = dict.fromkeys(
        ["content_commitment", "key_encipherment", "data_encipherment", "key_agreement",
         "encipher_only", "decipher_only"],
        False,
    )  # fmt: skip
    return x509.KeyUsage(digital_signature=True, key_cert_sign=ca, crl_sign=ca, **flags)


def create_ca(keys_dir: str | Path, swarm: str, *, force: bool = False) -> Path:
    """A new swarm CA in ``keys_dir``; refuses to replace an existing one unless ``force``."""
    if not _SWARM.match(swarm):
        raise KeysError(f"bad swarm name {swarm!r}")
    d = Path(keys_dir)
    if (d / "ca.pem").exists() and not force:
        raise KeysError(f"{d / 'ca.pem'} exists; use --force to replace the swarm CA")
    _prepare_dir(d)
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, swarm),
            x509.NameAttribute(NameOID.COMMON_NAME, f"swarm {swarm} CA"),
        ]
    )
    now = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=CA_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_key_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), False)
        .sign(key, hashes.SHA256())
    )
    _write_key(d / "ca.key", key)
    _write_cert(d / "ca.pem", cert)
    return d / "ca.pem"


def _san(hosts: Sequence[str]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for h in dict.fromkeys([*DEFAULT_HOSTS, *hosts]):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return names


def issue(keys_dir: str | Path, common_name: str, hosts: Sequence[str] = ()) -> Identity:
    """Issue (or re-issue) ``common_name``'s key and certificate, signed by the swarm CA."""
    d = Path(keys_dir)
    ca_cert, ca_key = _load_ca(d)
    key = ec.generate_private_key(ec.SECP256R1())
    now = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=LEAF_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_key_usage(ca=False), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(x509.SubjectAlternativeName(_san(hosts)), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), False
        )
        .sign(ca_key, hashes.SHA256())
    )
    ident = identity(d, common_name)
    _write_key(ident.key, key)
    _write_cert(ident.cert, cert)
    return ident


def _is_current(ident: Identity, ca: x509.Certificate, hosts: Sequence[str]) -> bool:
    """The leaf exists, is signed by this CA, still valid, and names every host."""
    if not (ident.cert.exists() and ident.key.exists()):
        return False
    try:
        cert = x509.load_pem_x509_certificate(ident.cert.read_bytes())
        cert.verify_directly_issued_by(ca)
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except (ValueError, TypeError, InvalidSignature, x509.ExtensionNotFound):
        return False
    if cert.not_valid_after_utc < _now() + dt.timedelta(days=30):
        return False
    return set(_san(hosts)) <= set(san)


def create_mavlink_key(keys_dir: str | Path, vehicle: int) -> Path:
    """A new random MAVLink signing key for ``vehicle`` (its folder made, owner-only)."""
    path = mavlink_key_path(keys_dir, vehicle)
    _prepare_dir(path.parent)
    _write(path, (secrets.token_bytes(32).hex() + "\n").encode(), 0o600)
    return path


def ensure_keys(
    keys_dir: str | Path,
    swarm: str,
    vehicles: Sequence[int],
    operators: Sequence[str] = ("operator",),
    routers: Sequence[int] = (),
    hosts: Sequence[str] = (),
) -> list[Path]:
    """Create what is missing in ``keys_dir``: the CA, then a certificate per vehicle,
    operator (common names ``operator`` / ``operator-<name>``) and router, and a MAVLink
    signing key per vehicle. A certificate not signed by the CA, near expiry, or missing one
    of ``hosts`` is re-issued. Returns the files written. Raises :class:`KeysError` if the
    directory holds another swarm's CA."""
    d = Path(keys_dir)
    written: list[Path] = []
    if not (d / "ca.pem").exists():
        written.append(create_ca(d, swarm))
    elif ca_swarm(d) != swarm:
        raise KeysError(f"{d / 'ca.pem'} is the CA of swarm {ca_swarm(d)!r}, not {swarm!r}")
    _prepare_dir(d)
    for op in operators:
        if not OPERATOR_CN.match(op):
            raise KeysError(f"bad operator common name {op!r} (operator or operator-<name>)")
    names = [vehicle_cn(v) for v in vehicles] + list(operators) + [router_cn(r) for r in routers]
    ca_cert, _ = _load_ca(d)
    for cn in dict.fromkeys(names):
        if not _is_current(identity(d, cn), ca_cert, hosts):
            written.append(issue(d, cn, hosts).cert)
    for v in vehicles:
        if not mavlink_key_path(d, v).exists():
            written.append(create_mavlink_key(d, v))
    return written


# --- command line ----------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dir", required=True, help="keys directory (created, mode 0700)")
    p.add_argument("--swarm", default="alpha")
    p.add_argument("--vehicles", type=int, default=0, help="vehicles 0..N-1")
    p.add_argument("--vehicle-id", type=int, action="append", default=[], help="one more id")
    p.add_argument(
        "--operator", action="append", default=[],
        help="operator name: '' gives CN operator, NAME gives operator-NAME (repeatable; "
        "default: one 'operator')",
    )  # fmt: skip
    p.add_argument("--routers", type=int, default=0, help="routers 0..K-1")
    p.add_argument("--host", action="append", default=[], help="extra DNS name or IP in SAN")
    p.add_argument("--force", action="store_true", help="replace an existing CA (re-issues all)")


def main(args: argparse.Namespace) -> int:
    d = Path(args.dir)
    try:
        if args.force:
            create_ca(d, args.swarm, force=True)
        vehicles = sorted({*range(args.vehicles), *args.vehicle_id})
        operators = [operator_cn(n) for n in args.operator] or ["operator"]
        written = ensure_keys(
            d, args.swarm, vehicles, operators, list(range(args.routers)), args.host
        )
    except (KeysError, ValueError) as err:
        print(f"swarm keys: {err}", file=sys.stderr)
        return 2
    for path in written:
        print(f"wrote {path}")
    if not written:
        print(f"{d}: nothing to do")
    return 0
