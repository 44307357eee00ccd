"""Zenoh security for the swarm: mutual TLS with the swarm's CA, and access control by
certificate common name (keys made by ``swarm keys``).

Who may do what on ``swarm/<s>/...`` (enforced by every node that holds the rules, on each
of its links; in a peer mesh every vehicle enforces them, with clients their router does):

* ``vehicle<j>`` may put only ``state/<j>``, ``urgent/<j>``, ``sensed/<j>`` and
  ``status/<j>``, declare only the liveliness token ``alive/<j>``, subscribe to ``state/*``,
  ``urgent/*``, ``sensed/*``, ``cmd``, ``cmd/<j>`` and the liveliness of ``alive/*``; it is
  sent only states (on both keys), sensed obstacles, ``cmd``, ``cmd/<j>`` and liveliness
  tokens;
* ``operator`` / ``operator-<name>`` may put ``cmd`` and ``cmd/*`` and subscribe to
  anything of the swarm (the monitor uses an operator identity);
* ``router<k>`` may do anything on the swarm's keys (it forwards for the others);
* anything else is denied, and only ``tls`` links exist: no certificate from the swarm CA,
  no session at all.

The rules depend on the swarm and its members, not on the node holding them: one
function builds them (pure, unit-tested); the node's own role only picks its certificate.
Zenoh filters a node's *egress* too: a node's own declarations and puts reach a subject
only where an egress rule allows it (an all-deny node receives nothing at all).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from swarm_common.identities import Identity, identity, operator_cn, router_cn, vehicle_cn

PUT = ["put", "delete"]
SUBSCRIBE = ["declare_subscriber"]
TOKEN = ["liveliness_token"]
LIVELINESS_READ = ["declare_liveliness_subscriber", "liveliness_query"]
ALL_MESSAGES = [
    "put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query",
]  # fmt: skip


class SecurityConfigError(ValueError):
    """A security setting that cannot work (plain endpoint in TLS mode, no roster...)."""


class ZenohSecurity(BaseModel):
    """The ``zenoh.security`` section: TLS identities and who belongs to the swarm."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    mode: Literal["tls", "plain"] = Field(
        "tls", description="tls: mutual TLS + access control; plain: neither (warned)"
    )
    keys: str | None = Field(None, description="keys directory made by `swarm keys`")
    cert: str | None = Field(None, description="own certificate (default KEYS/<cn>.pem)")
    key: str | None = Field(None, description="own private key (default KEYS/<cn>.key)")
    ca: str | None = Field(None, description="swarm CA certificate (default KEYS/ca.pem)")
    roster: list[int] = Field(
        default_factory=list, description="vehicle ids that belong to the swarm"
    )
    operators: list[str] = Field(
        default_factory=lambda: ["operator"], description="operator common names"
    )
    routers: list[int] = Field(default_factory=list, description="router ids (CN router<k>)")

    @model_validator(mode="after")
    def _complete(self) -> ZenohSecurity:
        if self.mode == "plain":
            return self
        if any(v < 0 for v in [*self.roster, *self.routers]):
            raise ValueError("vehicle and router ids are >= 0")
        for op in self.operators:
            if op != "operator" and not op.startswith("operator-"):
                raise ValueError(f"operator common name {op!r}: operator or operator-<name>")
        return self


def credentials(sec: ZenohSecurity, common_name: str) -> Identity:
    """The certificate, key and CA files of ``common_name`` under ``sec``."""
    base = identity(sec.keys or ".", common_name)
    return Identity(
        common_name,
        Path(sec.cert) if sec.cert else base.cert,
        Path(sec.key) if sec.key else base.key,
        Path(sec.ca) if sec.ca else base.ca,
    )


def tls_entries(ident: Identity) -> dict[str, Any]:
    """``transport/link/...``: only TLS links, both ends authenticated by the swarm CA."""
    for path in (ident.cert, ident.key, ident.ca):
        if not path.is_file():
            raise SecurityConfigError(f"{path}: missing (run `swarm keys`)")
    cert, key = str(ident.cert), str(ident.key)
    return {
        "transport/link/protocols": ["tls"],
        "transport/link/tls": {
            "root_ca_certificate": str(ident.ca),
            "listen_certificate": cert,
            "listen_private_key": key,
            "connect_certificate": cert,
            "connect_private_key": key,
            "enable_mtls": True,
            "verify_name_on_connect": True,
        },
    }


def _rule(rid: str, flow: str, messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {
        "id": rid, "messages": messages, "flows": [flow], "permission": "allow",
        "key_exprs": keys,
    }  # fmt: skip


def acl_rules(
    swarm: str,
    roster: Sequence[int],
    operators: Sequence[str] = ("operator",),
    routers: Sequence[int] = (),
) -> dict[str, Any]:
    """The ``access_control`` section: default deny, one subject per member's common name."""
    p = f"swarm/{swarm}"
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []

    def member(sid: str, cns: list[str], own: list[dict[str, Any]]) -> None:
        subjects.append({"id": sid, "cert_common_names": cns})
        rules.extend(own)
        policies.append({"id": sid, "rules": [r["id"] for r in own], "subjects": [sid]})

    hear = [f"{p}/state/*", f"{p}/urgent/*", f"{p}/sensed/*"]
    for j in dict.fromkeys(roster):
        cn = vehicle_cn(j)
        cmd = [f"{p}/cmd", f"{p}/cmd/{j}"]
        member(cn, [cn], [
            _rule(f"{cn}-put", "ingress", PUT, [f"{p}/state/{j}", f"{p}/urgent/{j}",
                                                f"{p}/sensed/{j}", f"{p}/status/{j}"]),
            _rule(f"{cn}-token", "ingress", TOKEN, [f"{p}/alive/{j}"]),
            _rule(f"{cn}-sub", "ingress", SUBSCRIBE, [*hear, *cmd]),
            _rule(f"{cn}-live", "ingress", LIVELINESS_READ, [f"{p}/alive/*"]),
            _rule(f"{cn}-hear", "egress", PUT, [*hear, *cmd]),
            _rule(f"{cn}-see", "egress", [*TOKEN, "reply"], [f"{p}/alive/*"]),
            _rule(f"{cn}-asked", "egress", SUBSCRIBE + LIVELINESS_READ, [f"{p}/**"]),
        ])  # fmt: skip
    if operators:
        ops = list(dict.fromkeys(operators))
        member("operators", ops, [
            _rule("operator-cmd", "ingress", PUT, [f"{p}/cmd", f"{p}/cmd/*"]),
            _rule("operator-watch", "ingress", SUBSCRIBE + LIVELINESS_READ, [f"{p}/**"]),
            _rule("operator-hear", "egress", [*PUT, *TOKEN, "reply"], [f"{p}/**"]),
            _rule("operator-asked", "egress", SUBSCRIBE + LIVELINESS_READ, [f"{p}/**"]),
        ])  # fmt: skip
    if routers:
        rts = [router_cn(k) for k in dict.fromkeys(routers)]
        member("routers", rts, [
            _rule("router-in", "ingress", ALL_MESSAGES, [f"{p}/**"]),
            _rule("router-out", "egress", ALL_MESSAGES, [f"{p}/**"]),
        ])  # fmt: skip
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def own_common_name(role: Literal["vehicle", "operator", "router"], which: int | str) -> str:
    """``vehicle<i>``, ``operator`` / ``operator-<name>`` or ``router<k>``."""
    if role == "vehicle":
        return vehicle_cn(int(which))
    if role == "router":
        return router_cn(int(which))
    return "operator" if which in ("", "operator") else operator_cn(str(which))


def security_entries(
    sec: ZenohSecurity, common_name: str, swarm: str, roster: Sequence[int] | None = None
) -> dict[str, Any]:
    """What to insert into a ``zenoh.Config`` for the node ``common_name`` (see
    :func:`own_common_name`): TLS and access control; nothing in plain mode. ``roster``
    (vehicle ids) defaults to ``sec.roster``."""
    if sec.mode == "plain":
        return {}
    if sec.keys is None and None in (sec.cert, sec.key, sec.ca):
        raise SecurityConfigError(
            "zenoh.security: tls (the default) needs `keys` (a directory made by `swarm keys`)"
            " or all of cert, key and ca; `mode: plain` turns security off (insecure)"
        )
    members = list(sec.roster if roster is None else roster)
    if not members:
        raise SecurityConfigError("tls mode needs the roster: the vehicle ids of the swarm")
    entries = tls_entries(credentials(sec, common_name))
    entries["access_control"] = acl_rules(swarm, members, sec.operators, sec.routers)
    return entries


def secure_endpoints(endpoints: Sequence[str], sec: ZenohSecurity) -> list[str]:
    """In tls mode, ``tcp/H:P`` becomes ``tls/H:P`` and ``tls/...`` stays; any other
    protocol is refused. Plain mode returns the endpoints unchanged."""
    if sec.mode == "plain":
        return list(endpoints)
    out: list[str] = []
    for ep in endpoints:
        proto, sep, rest = ep.partition("/")
        if not sep or proto not in ("tcp", "tls"):
            raise SecurityConfigError(
                f"endpoint {ep!r}: tls mode accepts only tls/HOST:PORT (or tcp/, converted)"
            )
        out.append(f"tls/{rest}")
    return out


def apply(config: Any, entries: Mapping[str, Any]) -> None:
    """Insert each entry into ``config`` (a ``zenoh.Config``) as JSON5 text."""
    for key, value in entries.items():
        config.insert_json5(key, json.dumps(value))


def _convert(value: Any, sec: ZenohSecurity) -> Any:
    if isinstance(value, dict):  # per-mode lists: {"router": [...], "peer": [...]}
        return {mode: secure_endpoints(eps, sec) for mode, eps in value.items()}
    return secure_endpoints(value, sec)


def secure(
    config: Any,
    sec: ZenohSecurity,
    common_name: str,
    swarm: str,
    roster: Sequence[int] | None = None,
) -> bool:
    """Make a built ``zenoh.Config`` secure in place: its listen and connect endpoints become
    ``tls/`` (others refused), then TLS and access control are inserted. Returns False (and
    changes nothing) in plain mode: the caller logs a warning."""
    if sec.mode == "plain":
        return False
    entries = security_entries(sec, common_name, swarm, roster)
    for key in ("listen/endpoints", "connect/endpoints"):
        entries[key] = _convert(json.loads(config.get_json(key)), sec)
    apply(config, entries)
    return True
