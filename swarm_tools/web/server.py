"""The web monitor's HTTP server: the page, its state as JSON, operator commands.

Stdlib only (:mod:`http.server`), bound to loopback. One thread polls the
:class:`~swarm_tools.fleet.watcher.SwarmWatcher` and keeps the newest snapshot; requests
only read it. ``GET /`` is the page with that snapshot inlined (it renders before any
request of its own), ``GET /state.json`` the snapshot, ``POST /command`` with
``{"command": "hold", "vehicle": 3}`` (``vehicle`` null or absent: all) sends an operator
command through the watcher's operator identity (:func:`swarm_tools.operator.send_and_wait`)
and answers who acknowledged. A bad request is a 400 with a one-line reason.

Every request needs the server's token (``?token=T``, or the ``X-Swarm-Token`` header the
page sends), a random secret printed only in the URL on the operator's terminal: the
operator's identity commands the swarm, and loopback is open to every local user and, by
cross-site requests, to any web page the operator's browser shows. Without it: 403.
"""

from __future__ import annotations

import hmac
import json
import secrets
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib.resources import files
from typing import Any
from urllib.parse import parse_qs, urlsplit

from companion.mission.states import Command
from swarm_common.fd_limit import OUT_OF_DESCRIPTORS, Spare, shed
from swarm_tools.fleet.watcher import SwarmWatcher
from swarm_tools.operator import ACK_TIMEOUT_S, send_and_wait
from swarm_tools.web.snapshot import Scene, snapshot

MAX_BODY = 1024
TOKEN_HEADER = "X-Swarm-Token"
REQUEST_TIMEOUT_S = 10.0  # s a connection may stay silent (before: for ever, a thread each)
FORBIDDEN = "no or wrong token: open the URL swarm monitor printed"
PAGE = files("swarm_tools.web").joinpath("page.html")


def to_json(data: Any) -> bytes:
    """JSON safe to inline in a ``<script>`` (no ``<`` to close it early)."""
    return json.dumps(data, separators=(",", ":")).replace("<", "\\u003c").encode()


def parse_command(body: bytes) -> tuple[Command, int | None]:
    """``{"command": NAME, "vehicle": N|null}`` → (command, vehicle); ValueError if bad."""
    try:
        d = json.loads(body)
    except (ValueError, RecursionError):  # not JSON, too deep, an integer of 4,300 digits
        raise ValueError("body is not JSON") from None
    if not isinstance(d, dict):
        raise ValueError("body is not a JSON object")
    try:
        command = Command(d.get("command"))
    except ValueError:
        raise ValueError(f"command: one of {', '.join(c.value for c in Command)}") from None
    vehicle = d.get("vehicle")
    if vehicle is not None and (type(vehicle) is not int or not 0 <= vehicle <= 243):
        raise ValueError("vehicle: a whole number 0..243, or null for all")
    return command, vehicle


class MonitorState:
    """The newest snapshot, refreshed by :meth:`run` from the watcher at ``rate`` Hz."""

    def __init__(self, watcher: SwarmWatcher, scene: Scene, rate: float) -> None:
        self.watcher, self.scene, self.rate = watcher, scene, rate
        self._lock = threading.Lock()
        self._json = to_json(self._snapshot({}))

    @property
    def json(self) -> bytes:
        with self._lock:
            return self._json

    def _snapshot(self, rates: dict[int, float]) -> dict[str, Any]:
        w = self.watcher
        return snapshot(w, self.scene, rates, time.monotonic(), w.sensed, time.time())

    def refresh(self, rates: dict[int, float]) -> None:
        data = to_json(self._snapshot(rates))
        with self._lock:
            self._json = data

    def run(self, stop: threading.Event) -> None:
        counts: dict[int, int] = {}
        last = time.monotonic()
        while not stop.wait(1.0 / self.rate):
            for heard in self.watcher.poll():
                counts[heard.msg.vehicle] = counts.get(heard.msg.vehicle, 0) + 1
            now = time.monotonic()
            rates = {v: c / max(now - last, 1e-3) for v, c in counts.items()}
            counts, last = {}, now
            self.refresh(rates)


def new_token() -> str:
    """A fresh secret for one server (128 bits, URL-safe)."""
    return secrets.token_urlsafe(16)


def presented_token(path: str, header: str | None) -> str:
    """The token a request carries: its header, else its ``token`` query value ("": none)."""
    if header:
        return header
    values = parse_qs(urlsplit(path).query).get("token", [])
    return values[0] if len(values) == 1 else ""


def handler(
    state: MonitorState, command_timeout: float, token: str,
    request_timeout: float = REQUEST_TIMEOUT_S,
) -> type[BaseHTTPRequestHandler]:  # fmt: skip
    """A request handler class bound to ``state``, answering only requests with ``token``;
    a connection silent for ``request_timeout`` s is closed (each holds a thread)."""
    if not token:
        raise ValueError("the web monitor needs a token")
    expected = token.encode()

    class Handler(BaseHTTPRequestHandler):
        server_version = "swarm-monitor"
        timeout = request_timeout

        def log_message(self, format: str, *args: Any) -> None:
            pass  # the operator's terminal is not an access log

        def _send(self, code: int, body: bytes, kind: str = "application/json") -> None:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("Referrer-Policy", "no-referrer")  # the URL holds the token
            self.end_headers()
            self.wfile.write(body)

        def _authorised(self) -> bool:
            given = presented_token(self.path, self.headers.get(TOKEN_HEADER)).encode()
            if hmac.compare_digest(given, expected):
                return True
            self._send(HTTPStatus.FORBIDDEN, to_json({"error": FORBIDDEN}))
            return False

        def do_GET(self) -> None:
            if not self._authorised():
                return
            route = self.path.split("?", 1)[0]
            if route == "/":
                page = PAGE.read_text().replace("/*STATE*/null", state.json.decode())
                page = page.replace('/*TOKEN*/""', to_json(token).decode())
                self._send(HTTPStatus.OK, page.encode(), "text/html; charset=utf-8")
            elif route == "/state.json":
                self._send(HTTPStatus.OK, state.json)
            else:
                self._send(HTTPStatus.NOT_FOUND, to_json({"error": "not found"}))

        def do_POST(self) -> None:
            if not self._authorised():
                return
            if self.path.split("?", 1)[0] != "/command":
                self._send(HTTPStatus.NOT_FOUND, to_json({"error": "not found"}))
                return
            try:
                length = int(self.headers.get("Content-Length") or 0)
                if not 0 < length <= MAX_BODY:
                    raise ValueError(f"a body of 1..{MAX_BODY} bytes")
                command, vehicle = parse_command(self.rfile.read(length))
            except ValueError as err:
                self._send(HTTPStatus.BAD_REQUEST, to_json({"error": str(err)}))
                return
            addressed, acked = send_and_wait(state.watcher, command, vehicle, command_timeout)
            answer = {"command": command.value, "vehicle": vehicle,
                      "addressed": sorted(addressed), "acknowledged": sorted(acked)}  # fmt: skip
            self._send(HTTPStatus.OK, to_json(answer))

    return Handler


class _Server(ThreadingHTTPServer):
    """An HTTP server that sheds the clients it has no descriptor for: the standard one,
    when ``accept`` fails with EMFILE, returns and is woken again at once by the same
    waiting client, a busy loop (a whole core, measured in session 13) until a descriptor
    is free. Shed clients are counted in ``refused``."""

    spare: Spare | None = None  # taken once listening: a failed bind has none to release
    refused = 0

    def server_activate(self) -> None:
        super().server_activate()
        self.spare = Spare()
        self.refused = 0

    def get_request(self) -> tuple[Any, Any]:
        try:
            return super().get_request()
        except OSError as err:
            if err.errno in OUT_OF_DESCRIPTORS:
                if self.spare is not None and shed(self.socket, self.spare):
                    self.refused += 1
                else:  # not even the spare: wait rather than spin
                    time.sleep(SHED_RETRY_S)
            raise

    def server_close(self) -> None:
        super().server_close()
        if self.spare is not None:
            self.spare.release()


SHED_RETRY_S = 0.2  # s the server waits when not even its spare descriptor can be had


def serve(
    watcher: SwarmWatcher,
    scene: Scene,
    port: int,
    rate: float,
    stop: threading.Event,
    on_listening: Any = print,
    command_timeout: float = ACK_TIMEOUT_S,
    token: str | None = None,
) -> None:
    """Serve on 127.0.0.1:``port`` (0: any free one) until ``stop`` is set; the URL with
    the token (``token``, or a fresh one) goes to ``on_listening``."""
    token = token or new_token()
    state = MonitorState(watcher, scene, rate)
    httpd = _Server(("127.0.0.1", port), handler(state, command_timeout, token))
    httpd.daemon_threads = True
    threads = [
        threading.Thread(target=state.run, args=(stop,), daemon=True),
        threading.Thread(target=httpd.serve_forever, args=(0.2,), daemon=True),
    ]
    for t in threads:
        t.start()
    on_listening(f"monitor: http://127.0.0.1:{httpd.server_address[1]}/?token={token}")
    try:
        stop.wait()
    finally:
        httpd.shutdown()
        httpd.server_close()
        threads[0].join(2.0)
