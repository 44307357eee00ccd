"""JSON integers of thousands of digits (Python parses up to 4,300) are refused as bad input,
never raised: ``math.isfinite`` and ``float`` of such an integer raise OverflowError.

Before, one operator command with ``"expires": 9…9`` raised out of the bus's take into the
companion's tick (a failed tick: zero velocity, the tick's states lost; three in a row, the
autopilot's hold, "internal error", never resumed by itself); a sensed obstacle's ``seen``
did the same through the sensed inbox, and a status's ``s`` or ``battery_v`` raised in
the watcher of ``swarm monitor`` and the recorder."""

from __future__ import annotations

import json

import pytest

from companion.bus.codec import PayloadError
from companion.bus.sensed_codec import decode_sensed
from companion.bus.vocabulary import FormatError, Status, decode_command
from swarm_tools.web.server import parse_command

HUGE = "9" * 4000


def test_a_command_with_a_huge_expiry_is_refused() -> None:
    with pytest.raises(FormatError) as err:
        decode_command(f'{{"cmd":"hold","id":"a","expires":{HUGE[:400]}}}'.encode())  # 1 KiB
    assert err.value.reason == "expiry"
    assert decode_command(b'{"cmd":"hold","id":"a","expires":5}').expires == 5.0


@pytest.mark.parametrize("key", ["s"])
def test_a_status_with_a_huge_progress_is_refused(key: str) -> None:
    with pytest.raises(FormatError):
        Status.from_json(f'{{"vehicle":1,"state":"x","{key}":{HUGE}}}'.encode())


@pytest.mark.parametrize("key", ["battery_v", "battery_pct", "autopilot_age"])
def test_a_status_with_a_huge_reading_shows_it_unknown(key: str) -> None:
    st = Status.from_json(f'{{"vehicle":1,"state":"x","{key}":{HUGE}}}'.encode())
    assert getattr(st, key) is None


def test_a_sensed_obstacle_seen_at_a_huge_time_is_refused() -> None:
    obstacle = {"id": 1, "seen": 0, "kind": "circle", "centre": [0, 0], "radius": 3}
    body = json.dumps({"v": 1, "vehicle": 2, "obstacles": [obstacle]})
    assert decode_sensed(body.encode(), 2)[0].seen == 0.0
    with pytest.raises(PayloadError) as err:
        decode_sensed(body.replace('"seen": 0', f'"seen": {HUGE}').encode(), 2)
    assert err.value.reason == "out_of_range"


@pytest.mark.parametrize("body", [f'{{"command":"hold","vehicle":{"9" * 5000}}}', "[" * 100_000])
def test_the_web_monitor_refuses_a_hostile_body_as_not_json(body: str) -> None:
    with pytest.raises(ValueError, match="not JSON"):
        parse_command(body.encode())


def test_a_hostile_command_on_the_bus_is_counted_and_the_take_goes_on() -> None:
    """Through a real (plain, local) Zenoh session: the take the tick makes returns, the
    hostile command counted ``reject_command``, a good one beside it kept."""
    from companion.bus.security import ZenohSecurity
    from companion.bus.vocabulary import SwarmKeys, encode_command
    from companion.bus.zenoh_bus import SwarmBus
    from companion.config import ZenohConfig
    from companion.mission.states import Command
    from tests.unit.test_bus_vocabulary import _take_until

    bus = SwarmBus(ZenohConfig(security=ZenohSecurity(mode="plain")), "unithuge", 1)
    try:
        cmd = SwarmKeys("unithuge").cmd()
        bus.session.put(cmd, f'{{"cmd":"hold","id":"x","expires":{HUGE[:400]}}}'.encode())
        bus.session.put(cmd, encode_command(Command.HOLD, "good", 5.0))
        inbox = _take_until(bus, lambda i: bool(i.commands) and i.rejects["reject_command"] > 0)
        assert [c.id for c in inbox.commands] == ["good"]
        assert inbox.rejects["reject_command"] == 1
    finally:
        bus.close()
