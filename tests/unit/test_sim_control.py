"""The simulator control port's guard: the run's token from the loopback, nothing else."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from sim_bridge.control import (
    MAX_REQUEST,
    ControlGuard,
    ControlTokenError,
    ensure_token_file,
    read_token_file,
    write_token_file,
)

LOOP = ("127.0.0.1", 40000)


def _req(**kw: object) -> bytes:
    return json.dumps(kw).encode()


def test_the_token_file_is_owner_only_and_refused_when_loose(tmp_path: Path) -> None:
    path = tmp_path / "t"
    token = write_token_file(path)
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert read_token_file(path) == token == ensure_token_file(path)
    with pytest.raises(FileExistsError):
        write_token_file(path)  # never over an existing file (a planted one included)
    path.chmod(0o644)
    with pytest.raises(ControlTokenError, match="chmod 600"):
        read_token_file(path)
    with pytest.raises(ControlTokenError):
        read_token_file(tmp_path / "missing")
    (tmp_path / "empty").write_text("")
    (tmp_path / "empty").chmod(0o600)
    with pytest.raises(ControlTokenError, match="empty"):
        read_token_file(tmp_path / "empty")


def test_only_the_token_from_the_loopback_is_admitted_and_each_refusal_counted() -> None:
    g = ControlGuard("s3cret")
    assert g.admit(_req(status=True, token="s3cret"), LOOP) == {"status": True}
    assert g.admit(_req(status=True, token="s3cret"), ("::1", 1, 0, 0)) == {"status": True}
    refused = [
        (_req(status=True), LOOP),
        (_req(status=True, token="s3cre"), LOOP),
        (_req(status=True, token=5), LOOP),
        (b'{"status": true, "token": "\\ud800"}', LOOP),  # a lone surrogate: no UTF-8
        (_req(status=True, token="s3cret"), ("10.0.0.2", 1)),
        (b"\xff", LOOP),
        (b"[]", LOOP),
        (b"not json", LOOP),
        (b" " * (MAX_REQUEST + 1), LOOP),
        (_req(status=True, token="s3cret"), None),
    ]
    for data, addr in refused:
        assert isinstance(g.admit(data, addr), str), (data, addr)
    assert g.refused == len(refused)


def test_a_fresh_token_lives_in_a_private_folder_removed_on_close() -> None:
    g, path = ControlGuard.open(None)
    assert os.stat(path.parent).st_mode & 0o777 == 0o700
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert g.admit(_req(status=True, token=read_token_file(path)), LOOP) == {"status": True}
    g.close()
    assert not path.parent.exists()
