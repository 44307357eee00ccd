"""The control port's guard: loopback senders with the run's secret only.

The control port injects faults, so a request must come from the loopback and carry the
run's token (``"token"`` in its JSON), read from a file only its owner can read. Anything
else is refused and counted; nothing a sender writes raises. :func:`request` is the client.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import os
import secrets
import shutil
import socket
import stat
import tempfile
from pathlib import Path
from typing import Any

MAX_REQUEST = 4096  # bytes: a control request is a line of JSON
TOKEN_NAME = "control.token"


class ControlTokenError(ValueError):
    """The control token file cannot be used (missing, empty, or readable by others)."""


def write_token_file(path: Path) -> str:
    """A fresh secret in a new file at ``path`` (mode 0600, never an existing file)."""
    token = secrets.token_hex(16)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return token


def read_token_file(path: Path) -> str:
    """The secret in ``path``; :class:`ControlTokenError` if the group or others can read
    or write it, it is not the user's own, or it is empty."""
    try:
        st = path.stat()
        if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise ControlTokenError(
                f"control token {path}: mode {stat.S_IMODE(st.st_mode):o}; "
                "only its owner may read it (chmod 600)"
            )
        if st.st_uid != os.getuid():
            raise ControlTokenError(f"control token {path}: not owned by this user")
        token = path.read_text().strip()
    except OSError as err:
        raise ControlTokenError(f"control token {path}: {err.strerror}") from err
    if not token:
        raise ControlTokenError(f"control token {path}: empty")
    return token


def ensure_token_file(path: Path) -> str:
    """The secret in ``path``, made there first (:func:`write_token_file`) if missing."""
    if path.exists():
        return read_token_file(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_token_file(path)


class ControlGuard:
    """Admits a control datagram or says why not; counts refusals (:attr:`refused`)."""

    def __init__(self, token: str, made_dir: Path | None = None) -> None:
        self._token = token.encode()
        self.made_dir = made_dir  # the private folder this run made for its token, if any
        self.refused = 0

    @classmethod
    def open(cls, path: Path | None) -> tuple[ControlGuard, Path]:
        """The guard for the token in ``path``, or (None) for a fresh token in a new private
        folder (mode 0700); with the token file's path, to tell the user."""
        if path is not None:
            return cls(read_token_file(path)), path
        folder = Path(tempfile.mkdtemp(prefix="sim-control-"))
        made = folder / TOKEN_NAME
        return cls(write_token_file(made), folder), made

    def admit(self, data: bytes, addr: Any) -> dict[str, Any] | str:
        """The request (without its token), or the reason it is refused (counted)."""
        reason = self._reason(data, addr)
        if isinstance(reason, str):
            self.refused += 1
        return reason

    def _reason(self, data: bytes, addr: Any) -> dict[str, Any] | str:
        try:
            if not ipaddress.ip_address(addr[0]).is_loopback:
                return "refused: not from the loopback"
        except (TypeError, ValueError, IndexError):
            return "refused: unknown sender"
        if len(data) > MAX_REQUEST:
            return "refused: too long"
        try:
            req = json.loads(data.decode())
        except (UnicodeDecodeError, ValueError):
            return "refused: not JSON"
        if not isinstance(req, dict):
            return "refused: not a JSON object"
        token = req.pop("token", None)
        try:
            right = isinstance(token, str) and hmac.compare_digest(token.encode(), self._token)
        except UnicodeError:  # a lone surrogate (JSON "\\ud800") has no UTF-8
            right = False
        if not right:
            return "refused: no or wrong token"
        return req

    def close(self) -> None:
        """Remove the private folder this run made, if it made one."""
        if self.made_dir is not None:
            shutil.rmtree(self.made_dir, ignore_errors=True)
            self.made_dir = None


def request(port: int, token: str, req: dict[str, Any], timeout: float = 3.0) -> dict[str, Any]:
    """Send one control request to the loopback ``port`` with ``token``; its JSON answer."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(timeout)
        s.sendto(json.dumps({**req, "token": token}).encode(), ("127.0.0.1", port))
        return dict(json.loads(s.recv(65536)))
