"""The web monitor's snapshot and HTTP server, fed by a fake watcher (loopback HTTP only)."""

from __future__ import annotations

import json
import threading
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import pytest

from companion.bus.codec import ARMED, FORMED, OFFBOARD, StateMsg
from companion.bus.vocabulary import Status
from companion.mission.obstacles import CircleObstacle
from companion.mission.path import line_path
from companion.mission.states import Command
from swarm_tools.fleet.sensed import SensedObstacle
from swarm_tools.fleet.watcher import Heard
from swarm_tools.web.server import (
    TOKEN_HEADER,
    MonitorState,
    handler,
    parse_command,
    presented_token,
    to_json,
)
from swarm_tools.web.snapshot import Scene, snapshot

NOW = 1000.0


@dataclass
class FakeWatcher:
    latest: dict[int, Heard] = field(default_factory=dict)
    alive: set[int] = field(default_factory=set)
    statuses: dict[int, Status] = field(default_factory=dict)
    sent: list[tuple[Command, int | None]] = field(default_factory=list)
    sensed: list[SensedObstacle] = field(default_factory=list)

    def poll(self) -> list[Heard]:
        return []

    def send(self, command: Command, vehicle: int | None = None) -> str:
        self.sent.append((command, vehicle))
        for v in self.alive if vehicle is None else {vehicle}:
            old = self.statuses[v]
            self.statuses[v] = Status(v, old.state, last_command_id="id1")
        return "id1"

    def acknowledged(self, cmd_id: str) -> set[int]:
        return {v for v, st in self.statuses.items() if st.last_command_id == cmd_id}


def _msg(vid: int, north: float, east: float, flags: int = ARMED | OFFBOARD) -> StateMsg:
    return StateMsg(vid, 7, 1, 0.0, (north, east, -9.5), (3.0, 4.0, 0.0), 12.0, 1.0, 0, 1, flags)


def _watcher() -> FakeWatcher:
    w = FakeWatcher()
    w.latest[0] = Heard(_msg(0, 10.0, 0.0, ARMED | OFFBOARD | FORMED), NOW - 0.2)
    w.latest[1] = Heard(_msg(1, -10.0, 0.0), NOW - 5.0)
    w.alive = {0, 1, 2}
    w.statuses = {
        0: Status(
            0,
            "transit",
            reason="formed",
            obstacles=(1,),
            mode="offboard",
            autopilot_link=True,
            autopilot_age=0.1,
            battery_v=15.2,
            battery_pct=43.0,
            gps_fix=3,
            gps_sats=11,
            zenoh_reopens=2,
            states_heard=99,
            states_missed=1,
        ),
        1: Status(1, "hold", reason="<script>alert(1)</script>"),
        2: Status(2, "wait_ready"),
    }
    return w


def test_snapshot_has_every_vehicle_the_ring_target_path_and_obstacles() -> None:
    scene = Scene("alpha", 10.0, line_path((0.0, 0.0), (40.0, 0.0), 10.0), {"centre": [0, 0]})
    s = snapshot(_watcher(), scene, {0: 9.96}, NOW)
    assert [v["id"] for v in s["vehicles"]] == [0, 1, 2]
    v0, v1, v2 = s["vehicles"]
    assert (v0["north"], v0["east"], v0["alt"], v0["speed"]) == (10.0, 0.0, 9.5, 5.0)
    assert v0["armed"] and v0["offboard"] and v0["formed"] and v0["fresh"]
    assert (v0["state"], v0["rate_hz"], v0["obstacles"]) == ("transit", 10.0, [1])
    assert v0["zenoh_reopens"] == 2 and v1["zenoh_reopens"] == 0
    assert v0["lost_pct"] == 1.0 and v1.get("lost_pct") is None
    assert (v0["mode"], v0["autopilot_link"], v0["autopilot_age_s"]) == ("offboard", True, 0.1)
    assert (v0["battery_v"], v0["battery_pct"], v0["gps_fix"], v0["gps_sats"]) == (
        15.2, 43.0, 3, 11,
    )  # fmt: skip
    assert v1["mode"] is None and v1["battery_v"] is None and v1["autopilot_link"] is False
    assert not v1["fresh"] and v1["age_s"] == 5.0
    assert "north" not in v2 and v2["state"] == "wait_ready"
    assert s["target"] == [12.0, 0.0]  # the path point at the median progress
    assert s["path"][0] == [0.0, 0.0] and s["path"][-1] == [40.0, 0.0]
    assert s["obstacles"] == [1] and s["radius"] == 10.0
    json.dumps(s, allow_nan=False)  # strict JSON: no NaN reaches the page


def test_snapshot_without_a_path_targets_the_centroid() -> None:
    s = snapshot(_watcher(), Scene("alpha", 10.0), {}, NOW)
    assert s["target"] == [0.0, 0.0] and s["path"] == []
    assert snapshot(FakeWatcher(), Scene("alpha", 10.0), {}, NOW)["target"] is None


def test_inlined_json_cannot_close_the_script() -> None:
    text = to_json(snapshot(_watcher(), Scene("a", 10.0), {}, NOW)).decode()
    assert "<" not in text and "\\u003cscript>" in text


@pytest.mark.parametrize(
    "body",
    [b"", b"nope", b"[]", b'{"command": "fly"}', b'{"command": "hold", "vehicle": -1}',
     b'{"command": "hold", "vehicle": "3"}', b'{"command": "hold", "vehicle": true}'],
)  # fmt: skip
def test_bad_commands_are_refused(body: bytes) -> None:
    with pytest.raises(ValueError):
        parse_command(body)


TOKEN = "s3cret-Token_1"


@contextmanager
def _server(w: FakeWatcher) -> Iterator[str]:
    """A monitor server on a free loopback port; its base URL."""
    from http.server import ThreadingHTTPServer

    state = MonitorState(w, Scene("alpha", 10.0), 10.0)  # type: ignore[arg-type]
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler(state, 1.0, TOKEN))
    threading.Thread(target=httpd.serve_forever, args=(0.05,), daemon=True).start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()


def _code(req: urllib.request.Request | str) -> int:
    try:
        return int(urllib.request.urlopen(req, timeout=5).status)
    except urllib.error.HTTPError as err:
        return err.code


def test_server_serves_the_page_the_state_and_commands() -> None:
    w = _watcher()
    disc = CircleObstacle(centre=(5.0, 0.0), radius=1.0, sensed=True)
    w.sensed = [SensedObstacle(4, disc, 990.0, 1, 0.0, frozenset({0, 1}))]
    with _server(w) as base:
        page = urllib.request.urlopen(f"{base}/?token={TOKEN}", timeout=5).read().decode()
        assert "/*STATE*/" not in page and '"swarm":"alpha"' in page
        assert "<script>alert" not in page
        assert f'const TOKEN = "{TOKEN}";' in page  # the page's own requests carry it
        get = urllib.request.Request(base + "/state.json", headers={TOKEN_HEADER: TOKEN})
        state_json = json.loads(urllib.request.urlopen(get, timeout=5).read())
        assert [v["id"] for v in state_json["vehicles"]] == [0, 1, 2]
        (sensed,) = state_json["sensed_obstacles"]  # the watcher's, who shared it first
        assert (sensed["id"], sensed["first_by"], sensed["known_by"]) == (4, 1, [0, 1])
        req = urllib.request.Request(
            base + "/command", data=b'{"command": "hold", "vehicle": 2}', method="POST",
            headers={TOKEN_HEADER: TOKEN},
        )  # fmt: skip
        answer = json.loads(urllib.request.urlopen(req, timeout=5).read())
        assert answer == {"command": "hold", "vehicle": 2, "addressed": [2], "acknowledged": [2]}
        assert w.sent == [(Command.HOLD, 2)]
        bad = urllib.request.Request(
            base + "/command", data=b'{"command": "x"}', method="POST",
            headers={TOKEN_HEADER: TOKEN},
        )  # fmt: skip
        assert _code(bad) == 400 and w.sent == [(Command.HOLD, 2)]
        assert _code(f"{base}/etc/passwd?token={TOKEN}") == 404


@pytest.mark.parametrize(
    "headers, query",
    [({}, ""), ({TOKEN_HEADER: "guess"}, ""), ({}, "?token=guess"), ({}, "?token="),
     ({"Content-Type": "text/plain", "Origin": "http://evil.example"}, ""),
     ({}, f"?token={TOKEN}&token=x"), ({TOKEN_HEADER: TOKEN[:-1]}, "")],
)  # fmt: skip
def test_without_the_token_nothing_is_served_and_nothing_commanded(
    headers: dict[str, str], query: str
) -> None:
    """Loopback is every local user's, and a cross-site form post reaches it from any page
    the operator's browser shows: neither may command the swarm as the operator, nor read
    its state or the page (which holds the token)."""
    w = _watcher()
    with _server(w) as base:
        for body in (b'{"command": "land"}', b'{"command": "hold", "vehicle": 1}'):
            post = urllib.request.Request(
                base + "/command" + query, data=body, method="POST", headers=headers
            )
            assert _code(post) == 403
        for route in ("/", "/state.json"):
            assert _code(urllib.request.Request(base + route + query, headers=headers)) == 403
        assert w.sent == []


def test_the_token_comes_from_the_header_first_else_the_one_query_value() -> None:
    assert presented_token("/?token=abc", None) == "abc"
    assert presented_token("/state.json?x=1&token=abc", "") == "abc"
    assert presented_token("/?token=abc", "hdr") == "hdr"
    assert presented_token("/?token=a&token=b", None) == ""
    assert presented_token("/", None) == ""
    with pytest.raises(ValueError):
        handler(None, 1.0, "")  # type: ignore[arg-type]


def test_a_silent_connection_is_closed_and_does_not_hold_a_thread_for_ever() -> None:
    import socket
    from http.server import ThreadingHTTPServer

    state = MonitorState(_watcher(), Scene("alpha", 10.0), 10.0)  # type: ignore[arg-type]
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler(state, 1.0, TOKEN, 0.3))
    threading.Thread(target=httpd.serve_forever, args=(0.05,), daemon=True).start()
    try:
        with socket.create_connection(httpd.server_address[:2], timeout=5) as idle:
            idle.sendall(b"GET / HTTP/1.1\r\n")  # and then nothing (slowloris)
            assert idle.recv(1024) == b""  # closed by the server, well before our 5 s
    finally:
        httpd.shutdown()
        httpd.server_close()
