"""The access-control rule builder, endpoint checks, the config section and the key maker."""

from __future__ import annotations

import json
import stat
from pathlib import Path
from typing import Any

import pytest
from cryptography import x509
from pydantic import ValidationError

from companion.bus.security import (
    SecurityConfigError,
    ZenohSecurity,
    acl_rules,
    apply,
    own_common_name,
    secure,
    secure_endpoints,
    security_entries,
)
from swarm_tools.keys import (
    KeysError,
    create_ca,
    create_mavlink_key,
    ensure_keys,
    read_mavlink_key,
)

P = "swarm/alpha"


def granted(acl: dict[str, Any], cn: str, flow: str, message: str) -> set[str]:
    """Key expressions on which subject ``cn`` is allowed ``message`` in ``flow``."""
    subjects = {s["id"] for s in acl["subjects"] if cn in s["cert_common_names"]}
    rule_ids = {r for p in acl["policies"] if set(p["subjects"]) & subjects for r in p["rules"]}
    return {
        k
        for r in acl["rules"]
        if r["id"] in rule_ids and flow in r["flows"] and message in r["messages"]
        for k in r["key_exprs"]
    }


def test_default_deny_and_every_reference_resolves() -> None:
    acl = acl_rules("alpha", [0, 1, 2], ["operator", "operator-bob"], [0])
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    rule_ids = [r["id"] for r in acl["rules"]]
    subject_ids = [s["id"] for s in acl["subjects"]]
    assert len(set(rule_ids)) == len(rule_ids) and len(set(subject_ids)) == len(subject_ids)
    for p in acl["policies"]:
        assert set(p["rules"]) <= set(rule_ids) and set(p["subjects"]) <= set(subject_ids)
    assert all(r["permission"] == "allow" for r in acl["rules"])


def test_a_vehicle_may_publish_only_its_own_keys() -> None:
    acl = acl_rules("alpha", [0, 1, 2])
    own = {f"{P}/state/1", f"{P}/urgent/1", f"{P}/sensed/1", f"{P}/status/1"}
    assert granted(acl, "vehicle1", "ingress", "put") == own
    assert granted(acl, "vehicle1", "ingress", "delete") == own
    assert granted(acl, "vehicle1", "ingress", "liveliness_token") == {f"{P}/alive/1"}
    assert granted(acl, "vehicle1", "ingress", "declare_subscriber") == {
        f"{P}/state/*", f"{P}/urgent/*", f"{P}/sensed/*", f"{P}/cmd", f"{P}/cmd/1",
    }  # fmt: skip
    assert granted(acl, "vehicle1", "ingress", "declare_liveliness_subscriber") == {f"{P}/alive/*"}
    for message in ("query", "declare_queryable", "reply"):
        assert granted(acl, "vehicle1", "ingress", message) == set()


def test_a_vehicle_is_sent_states_its_commands_and_tokens_only() -> None:
    acl = acl_rules("alpha", [0, 1])
    assert granted(acl, "vehicle0", "egress", "put") == {
        f"{P}/state/*", f"{P}/urgent/*", f"{P}/sensed/*", f"{P}/cmd", f"{P}/cmd/0",
    }  # fmt: skip
    assert granted(acl, "vehicle0", "egress", "liveliness_token") == {f"{P}/alive/*"}
    # the receiving node's own declarations must reach the subject, or nothing is routed
    assert granted(acl, "vehicle0", "egress", "declare_subscriber") == {f"{P}/**"}


def test_only_operators_may_command() -> None:
    acl = acl_rules("alpha", [0, 1], ["operator", "operator-bob"])
    for op in ("operator", "operator-bob"):
        assert granted(acl, op, "ingress", "put") == {f"{P}/cmd", f"{P}/cmd/*"}
        assert granted(acl, op, "ingress", "declare_subscriber") == {f"{P}/**"}
        assert granted(acl, op, "ingress", "liveliness_token") == set()
    for cn in ("vehicle0", "vehicle1"):
        assert not any("cmd" in k for k in granted(acl, cn, "ingress", "put"))


def test_strangers_and_other_swarms_get_nothing() -> None:
    acl = acl_rules("alpha", [0, 1], ["operator"], [0])
    for cn in ("vehicle7", "operator-eve", "router1", ""):
        for flow in ("ingress", "egress"):
            assert granted(acl, cn, flow, "put") == set()
    every_key = {k for r in acl["rules"] for k in r["key_exprs"]}
    assert all(k.startswith(f"{P}/") for k in every_key)
    assert granted(acl, "router0", "ingress", "put") == {f"{P}/**"}


def test_no_routers_no_router_subject() -> None:
    acl = acl_rules("alpha", [0])
    assert all("router" not in s["id"] for s in acl["subjects"])


def test_endpoints_must_be_tls() -> None:
    sec = ZenohSecurity(mode="tls", keys="/k", roster=[0])
    assert secure_endpoints(["tcp/127.0.0.1:7447", "tls/[::]:7448"], sec) == [
        "tls/127.0.0.1:7447",
        "tls/[::]:7448",
    ]
    for bad in ("udp/127.0.0.1:7447", "quic/h:1", "nonsense"):
        with pytest.raises(SecurityConfigError, match="tls"):
            secure_endpoints([bad], sec)
    assert secure_endpoints(["udp/h:1"], ZenohSecurity(mode="plain")) == ["udp/h:1"]


def test_config_section_is_strict() -> None:
    assert ZenohSecurity().mode == "tls"  # secure by default
    with pytest.raises(SecurityConfigError, match="swarm keys"):
        security_entries(ZenohSecurity(roster=[0]), "vehicle0", "alpha")  # no keys, no files
    with pytest.raises(ValidationError):
        ZenohSecurity.model_validate({"mode": "tls", "keys": "k", "typo": 1})
    with pytest.raises(ValidationError):
        ZenohSecurity(mode="tls", keys="k", operators=["admin"])
    with pytest.raises(ValidationError):
        ZenohSecurity(mode="tls", keys="k", roster=[-1])
    sec = ZenohSecurity(mode="tls", keys="k")
    with pytest.raises(ValidationError):
        sec.mode = "plain"  # type: ignore[misc]


def test_own_common_names() -> None:
    assert own_common_name("vehicle", 3) == "vehicle3"
    assert own_common_name("router", 0) == "router0"
    assert own_common_name("operator", "") == "operator"
    assert own_common_name("operator", "bob") == "operator-bob"


class FakeConfig:
    def __init__(self) -> None:
        self.inserted: dict[str, str] = {}

    def insert_json5(self, key: str, value: str) -> None:
        self.inserted[key] = value


def test_entries_plain_empty_tls_complete(tmp_path: Path) -> None:
    assert security_entries(ZenohSecurity(mode="plain"), "vehicle0", "alpha") == {}
    ensure_keys(tmp_path, "alpha", [0, 1])
    sec = ZenohSecurity(mode="tls", keys=str(tmp_path), roster=[0, 1])
    entries = security_entries(sec, "vehicle1", "alpha")
    tls = entries["transport/link/tls"]
    assert tls["enable_mtls"] is True
    assert tls["listen_certificate"] == tls["connect_certificate"] == str(tmp_path / "vehicle1.pem")
    assert tls["root_ca_certificate"] == str(tmp_path / "ca.pem")
    assert entries["transport/link/protocols"] == ["tls"]
    assert entries["access_control"]["default_permission"] == "deny"
    cfg = FakeConfig()
    apply(cfg, entries)
    assert set(cfg.inserted) == set(entries)
    assert json.loads(cfg.inserted["transport/link/tls"])["enable_mtls"] is True
    with pytest.raises(SecurityConfigError, match="missing"):
        security_entries(sec, "vehicle5", "alpha")
    with pytest.raises(SecurityConfigError, match="roster"):
        security_entries(ZenohSecurity(mode="tls", keys=str(tmp_path)), "vehicle0", "alpha")


def test_keys_layout_permissions_and_names(tmp_path: Path) -> None:
    d = tmp_path / "keys"
    written = ensure_keys(d, "alpha", [0, 3], ["operator"], [0], ["10.1.2.3", "gs.local"])
    names = {p.name for p in written}
    assert names == {
        "ca.pem", "vehicle0.pem", "vehicle3.pem", "operator.pem", "router0.pem",
        "vehicle0.mavlink.key", "vehicle3.mavlink.key",
    }  # fmt: skip
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    for key in d.glob("*.key"):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600, key
    cert = x509.load_pem_x509_certificate((d / "vehicle3.pem").read_bytes())
    cn = cert.subject.get_attributes_for_oid(x509.oid.NameOID.COMMON_NAME)[0].value
    assert cn == "vehicle3"
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(san.get_values_for_type(x509.DNSName)) == {"localhost", "gs.local"}
    assert {str(a) for a in san.get_values_for_type(x509.IPAddress)} == {"127.0.0.1", "10.1.2.3"}
    ca = x509.load_pem_x509_certificate((d / "ca.pem").read_bytes())
    cert.verify_directly_issued_by(ca)
    assert len(read_mavlink_key(d, 3)) == 32
    assert read_mavlink_key(d, 0) != read_mavlink_key(d, 3)
    # idempotent; a new host re-issues the certificates, not the CA
    assert ensure_keys(d, "alpha", [0, 3], ["operator"], [0], ["10.1.2.3"]) == []
    again = ensure_keys(d, "alpha", [3], ["operator"], [], ["10.9.9.9"])
    assert {p.name for p in again} == {"vehicle3.pem", "operator.pem"}


def test_existing_ca_is_kept_unless_forced(tmp_path: Path) -> None:
    ensure_keys(tmp_path, "alpha", [0])
    before = (tmp_path / "ca.pem").read_bytes()
    with pytest.raises(KeysError, match="--force"):
        create_ca(tmp_path, "alpha")
    with pytest.raises(KeysError, match="swarm 'alpha'"):
        ensure_keys(tmp_path, "beta", [0])
    create_ca(tmp_path, "alpha", force=True)
    assert (tmp_path / "ca.pem").read_bytes() != before
    # the old vehicle certificate is no longer the new CA's: re-issued
    assert {p.name for p in ensure_keys(tmp_path, "alpha", [0])} == {"vehicle0.pem", "operator.pem"}


def test_keys_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from swarm_tools.cli import main

    d = tmp_path / "k"
    assert main(["keys", "--dir", str(d), "--vehicles", "2", "--operator", "bob"]) == 0
    assert (d / "operator-bob.pem").exists() and (d / "vehicle1.key").exists()
    assert main(["keys", "--dir", str(d), "--vehicles", "2", "--operator", "bob"]) == 0
    assert "nothing to do" in capsys.readouterr().out
    assert main(["keys", "--dir", str(d), "--operator", "Bad Name"]) == 2


def test_secure_converts_a_built_zenoh_config(tmp_path: Path) -> None:
    import zenoh

    ensure_keys(tmp_path, "alpha", [0])
    c = zenoh.Config()
    c.insert_json5("connect/endpoints", '["tcp/127.0.0.1:7447"]')
    assert secure(c, ZenohSecurity(mode="plain"), "vehicle0", "alpha") is False
    assert json.loads(c.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    sec = ZenohSecurity(mode="tls", keys=str(tmp_path), roster=[0])
    assert secure(c, sec, "vehicle0", "alpha") is True
    assert json.loads(c.get_json("connect/endpoints")) == ["tls/127.0.0.1:7447"]
    assert json.loads(c.get_json("listen/endpoints"))["peer"] == ["tls/[::]:0"]
    assert json.loads(c.get_json("transport/link/tls/enable_mtls")) is True
    assert json.loads(c.get_json("access_control/default_permission")) == "deny"
    bad = zenoh.Config()
    bad.insert_json5("listen/endpoints", '["udp/127.0.0.1:7447"]')
    with pytest.raises(SecurityConfigError):
        secure(bad, sec, "vehicle0", "alpha")


def test_a_mavlink_key_is_created_in_a_folder_that_did_not_exist(tmp_path: Path) -> None:
    path = create_mavlink_key(tmp_path / "new" / "mavkeys", 3)
    assert len(bytes.fromhex(path.read_text().strip())) == 32
    assert path.stat().st_mode & 0o777 == 0o600
    assert path.parent.stat().st_mode & 0o777 == 0o700
