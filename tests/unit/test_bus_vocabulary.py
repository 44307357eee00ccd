"""The swarm bus vocabulary: keys, the one id parser, commands, statuses, presence; and the
bus's decoded inbox (a real Zenoh session that listens nowhere: local delivery only)."""

from __future__ import annotations

import contextlib
import json
import math
import select
import time
from collections.abc import Callable, Iterator
from types import SimpleNamespace

import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.bus import codec
from companion.bus.codec import StateMsg
from companion.bus.interface import Bus, Inbox, OperatorCommand
from companion.bus.security import ZenohSecurity
from companion.bus.vocabulary import (
    MAX_COMMAND_BYTES,
    FormatError,
    Status,
    SwarmKeys,
    decode_command,
    encode_command,
)
from companion.bus.zenoh_bus import MAX_COMMANDS_PER_TAKE, SwarmBus
from companion.config import ZenohConfig
from companion.mission.states import Command
from companion.neighbours import NeighbourTable
from swarm_tools.fleet.watcher import SwarmWatcher

KEYS = SwarmKeys("alpha")
KINDS = ("state", "alive", "cmd", "status")


@given(st.integers(0, 65535), st.sampled_from(KINDS))
def test_keys_round_trip(vehicle: int, kind: str) -> None:
    key = KEYS.key(kind, vehicle)  # type: ignore[arg-type]
    assert key == f"swarm/alpha/{kind}/{vehicle}"
    assert KEYS.vehicle_in(key, kind) == vehicle  # type: ignore[arg-type]
    for other in set(KINDS) - {kind}:
        assert KEYS.vehicle_in(key, other) is None  # type: ignore[arg-type]
    assert SwarmKeys("beta").vehicle_in(key, kind) is None  # type: ignore[arg-type]


def test_named_keys_and_wildcards() -> None:
    assert KEYS.state(3) == "swarm/alpha/state/3"
    assert KEYS.alive(3) == "swarm/alpha/alive/3"
    assert KEYS.status(3) == "swarm/alpha/status/3"
    assert KEYS.cmd() == "swarm/alpha/cmd"
    assert KEYS.cmd(3) == "swarm/alpha/cmd/3"
    assert KEYS.every("state") == "swarm/alpha/state/*"
    assert zenoh.KeyExpr(KEYS.every("alive")).intersects(zenoh.KeyExpr(KEYS.alive(12)))


@pytest.mark.parametrize(
    "key",
    [
        "swarm/alpha/state/x",
        "swarm/alpha/state/",
        "swarm/alpha/state",
        "swarm/alpha/state/-1",
        "swarm/alpha/state/65536",
        "swarm/alpha/state/007",  # not canonical: one vehicle, one key
        "swarm/alpha/state/1.5",
        "swarm/alpha/state/²",  # a Unicode digit int() refuses
        "swarm/alpha/state/٣",  # a Unicode digit int() accepts
        "swarm/alpha/state/3/extra",
        "swarm/alpha/x/state/3",
        "swarm/alphax/state/3",
        "swarm/beta/state/3",
        "swarm/alpha/cmd",
        "",
    ],
)
def test_malformed_keys_have_no_vehicle(key: str) -> None:
    assert KEYS.vehicle_in(key, "state") is None


@settings(max_examples=300)
@given(st.text(max_size=40))
def test_vehicle_in_never_raises(tail: str) -> None:
    vid = KEYS.vehicle_in(f"swarm/alpha/state/{tail}", "state")
    assert vid is None or KEYS.state(vid) == f"swarm/alpha/state/{tail}"


@pytest.mark.parametrize("name", ["", "a/b", "a*", "$x", "a?b", "a#"])
def test_bad_swarm_names_are_refused(name: str) -> None:
    with pytest.raises(ValueError):
        SwarmKeys(name)


@pytest.mark.parametrize("vehicle", [-1, 65536, True, 1.0])
def test_keys_refuse_ids_the_codec_cannot_carry(vehicle: object) -> None:
    with pytest.raises(ValueError):
        KEYS.state(vehicle)  # type: ignore[arg-type]


def test_presence_of_liveliness_samples() -> None:
    put, delete = zenoh.SampleKind.PUT, zenoh.SampleKind.DELETE
    assert KEYS.presence(SimpleNamespace(key_expr="swarm/alpha/alive/4", kind=put)) == (4, True)
    assert KEYS.presence(SimpleNamespace(key_expr="swarm/alpha/alive/4", kind=delete)) == (
        4,
        False,
    )
    assert KEYS.presence(SimpleNamespace(key_expr="swarm/alpha/alive/x", kind=put)) is None
    assert KEYS.presence(SimpleNamespace(key_expr="swarm/alpha/state/4", kind=put)) is None


# ----------------------------------------------------------------------- commands
@pytest.mark.parametrize("command", list(Command))
def test_command_round_trip(command: Command) -> None:
    back = decode_command(encode_command(command, "abc", 1234.5))
    assert back == OperatorCommand(command, "abc", 1234.5)


def test_a_command_needs_an_id_and_an_expiry() -> None:
    for payload, reason in (
        (b'{"cmd": "hold", "expires": 5}', "id"),
        (b'{"cmd": "hold", "id": "", "expires": 5}', "id"),
        (b'{"cmd": "hold", "id": "a"}', "expiry"),
        (b'{"cmd": "hold", "id": "a", "expires": "soon"}', "expiry"),
        (b'{"cmd": "hold", "id": "a", "expires": true}', "expiry"),
        (b'{"cmd": "hold", "id": "a", "expires": NaN}', "expiry"),
    ):
        with pytest.raises(FormatError) as err:
            decode_command(payload)
        assert err.value.reason == reason, payload
    with pytest.raises(ValueError):
        encode_command(Command.HOLD, "a", math.inf)


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"", "json"),
        (b"start", "json"),
        (b'{"cmd": "start"', "json"),
        (b"\xff\xfe", "json"),
        (b"[" * 900 + b"]" * 100, "json"),
        (b'"start"', "shape"),
        (b"[]", "shape"),
        (b"{}", "shape"),
        (b'{"command": "start"}', "shape"),
        (b'{"cmd": 1}', "shape"),
        (b'{"cmd": null}', "shape"),
        (b'{"cmd": "takeoff"}', "unknown"),
        (b'{"cmd": "START"}', "unknown"),
        (b'{"cmd": "start", "id": 5}', "id"),
        (b'{"cmd": "start", "id": null}', "id"),
        (json.dumps({"cmd": "start", "id": "x" * 65}).encode(), "id"),
        (json.dumps({"cmd": "start", "id": "x" * MAX_COMMAND_BYTES}).encode(), "oversize"),
    ],
)
def test_bad_commands_are_rejected_with_a_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(FormatError) as err:
        decode_command(payload)
    assert err.value.reason == reason


def test_an_id_too_long_cannot_be_sent() -> None:
    with pytest.raises(ValueError):
        encode_command(Command.START, "x" * 65, 1.0)


@settings(max_examples=300)
@given(st.binary(max_size=MAX_COMMAND_BYTES + 10))
def test_command_decode_never_raises_anything_but_rejected(payload: bytes) -> None:
    with contextlib.suppress(FormatError):
        decode_command(payload)


# ------------------------------------------------------------------------- status
def _status(**kw: object) -> Status:
    base: dict[str, object] = dict(
        vehicle=2, state="transit", reason="formed", phase=1, s=12.25, formed=True,
        neighbours=3, last_command="start", last_command_id="17f", overruns=4, ticks=900,
        early_ticks=7, rejects={"reject_key": 2, "reject_size": 1},
    )  # fmt: skip
    base.update(kw)
    return Status(**base)  # type: ignore[arg-type]


def test_status_round_trip() -> None:
    for st_ in (
        _status(),
        _status(last_command=None, last_command_id=None, rejects={}),
        _status(role="follower", leader=3, hop=2),
        _status(zenoh_reopens=2, states_sent=450, states_heard=9000, states_missed=12),
        _status(
            mode="offboard",
            autopilot_link=True,
            autopilot_age=0.25,
            battery_v=15.9,
            battery_pct=68.0,
            gps_fix=3,
            gps_sats=12,
        ),
    ):
        assert Status.from_json(st_.to_json()) == st_
    assert set(json.loads(_status().to_json())) == {
        "vehicle", "state", "reason", "phase", "s", "formed", "neighbours", "last_command",
        "last_command_id", "rejects", "overruns", "ticks", "early_ticks", "progress_held",
        "obstacles", "role", "leader", "hop", "mode", "autopilot_link", "autopilot_age",
        "battery_v", "battery_pct", "gps_fix", "gps_sats", "zenoh_reopens", "states_sent",
        "states_heard", "states_missed",
    }  # fmt: skip


def test_a_status_of_an_older_daemon_has_the_autopilot_unknown() -> None:
    old = {k: v for k, v in _status(battery_v=15.0).to_dict().items()}
    for new_field in ("mode", "autopilot_link", "autopilot_age", "battery_v", "battery_pct",
                      "gps_fix", "gps_sats"):  # fmt: skip
        del old[new_field]
    got = Status.from_json(json.dumps(old).encode())
    assert got == _status() and got.battery_v is None and got.gps_sats is None
    assert (got.mode, got.autopilot_link) == ("", False)


def test_autopilot_numbers_that_are_not_finite_are_unknown() -> None:
    body = {**_status().to_dict(), "battery_v": "15 V", "battery_pct": None}
    got = Status.from_json(json.dumps(body).encode())
    assert (got.battery_v, got.battery_pct) == (None, None)
    got = Status.from_json(json.dumps({**body, "autopilot_age": float("inf")}).encode())
    assert got.autopilot_age is None


def test_status_autopilot_fields_of_the_wrong_type_are_rejected() -> None:
    for bad in ({"mode": 3}, {"autopilot_link": 1}, {"gps_fix": 3.0}, {"gps_sats": "12"}):
        d = {**_status().to_dict(), **bad}
        with pytest.raises(FormatError):
            Status.from_json(json.dumps(d).encode())


def test_status_role_of_the_wrong_type_is_rejected() -> None:
    for bad in ({"role": 3}, {"leader": "3"}, {"hop": True}, {"hop": 1.5}):
        d = {**_status().to_dict(), **bad}
        with pytest.raises(FormatError):
            Status.from_json(json.dumps(d).encode())


def test_status_defaults_and_unknown_fields() -> None:
    got = Status.from_json(b'{"vehicle": 1, "state": "ready", "extra": [1]}')
    assert got == Status(vehicle=1, state="ready")


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        b"[]",
        b'{"state": "ready"}',
        b'{"vehicle": 1}',
        b'{"vehicle": "1", "state": "ready"}',
        b'{"vehicle": true, "state": "ready"}',
        b'{"vehicle": 70000, "state": "ready"}',
        b'{"vehicle": 1, "state": 3}',
        b'{"vehicle": 1, "state": "ready", "s": "far"}',
        b'{"vehicle": 1, "state": "ready", "formed": 1}',
        b'{"vehicle": 1, "state": "ready", "ticks": 1.5}',
        b'{"vehicle": 1, "state": "ready", "rejects": {"reject_key": "2"}}',
        b'{"vehicle": 1, "state": "ready", "rejects": []}',
        b'{"vehicle": 1, "state": "ready", "last_command_id": 7}',
        b'{"vehicle": 1, "state": "' + b"x" * 9000 + b'"}',
    ],
)
def test_bad_statuses_are_rejected(payload: bytes) -> None:
    with pytest.raises(FormatError):
        Status.from_json(payload)


# ---------------------------------------------------------------- the bus's inbox
def _state(vehicle: int, seq: int = 1, flags: int = 0) -> StateMsg:
    return StateMsg(vehicle, 1, seq, 0.0, (1.0, 2.0, -8.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, flags)


SURPRISED = codec.SURPRISE  # a state its sender flagged a surprise


def _take_until(bus: SwarmBus, done: Callable[[Inbox], bool], timeout: float = 3.0) -> Inbox:
    """Takes merged (states, commands and rejects summed; the last presence) until
    ``done(merged)`` or the timeout: callbacks run on Zenoh's threads, a moment later."""
    merged = Inbox()
    deadline = time.monotonic() + timeout
    while not done(merged) and time.monotonic() < deadline:
        time.sleep(0.02)
        i = bus.take()
        merged = Inbox(
            merged.states + i.states, merged.commands + i.commands, i.alive,
            merged.left | i.left, merged.rejects + i.rejects,
        )  # fmt: skip
    return merged


@pytest.fixture
def bus() -> Iterator[SwarmBus]:
    b = SwarmBus(ZenohConfig(security=ZenohSecurity(mode="plain")), "unitbus", 1)
    yield b
    b.close()


def test_bus_inbox_is_decoded_validated_and_counted(bus: SwarmBus) -> None:
    as_used: Bus = bus  # structurally a Bus, as the daemon uses it
    put = bus.session.put
    keys = SwarmKeys("unitbus")
    _take_until(bus, lambda i: 1 in i.alive)  # our own token: the session delivers locally
    put(keys.state(2), codec.encode(_state(2, 1)))
    put(keys.state(2), codec.encode(_state(2, 2)))  # newest per sender is kept
    put(keys.state(3), codec.encode(_state(4)))  # id in the payload differs from the key
    put("unitbus_other", b"")  # another key space entirely: never heard
    put("swarm/unitbus/state/x", codec.encode(_state(5)))  # malformed key: never decoded
    put("swarm/unitbus/state/05", codec.encode(_state(5)))
    put(keys.state(6), b"x" * 4096)
    as_used.publish_state(_state(1))  # our own echo: skipped
    put(keys.cmd(), encode_command(Command.START, "a", 5.0))
    put(keys.cmd(1), b'{"cmd": "fly"}')
    put(keys.cmd(1), encode_command(Command.HOLD, "b", 5.0))
    put(keys.cmd(9), encode_command(Command.LAND, "c", 5.0))  # not for us
    inbox = _take_until(bus, lambda i: len(i.commands) == 2 and sum(i.rejects.values()) == 5)
    time.sleep(0.1)
    assert bus.take() == Inbox(alive=frozenset({1}))  # nothing else came: all was drained
    assert [(m.vehicle, m.seq) for m in inbox.states] == [(2, 2)]
    # The two command keys have a subscriber each: their order between them is not kept.
    assert set(inbox.commands) == {
        OperatorCommand(Command.START, "a", 5.0),
        OperatorCommand(Command.HOLD, "b", 5.0),
    }
    assert inbox.rejects == {
        "reject_id_mismatch": 1,
        "reject_key": 2,
        "reject_oversize": 1,
        "reject_command": 1,
    }
    assert inbox.alive == frozenset({1}) and inbox.left == frozenset()


def test_bus_bounds_the_commands_it_keeps(bus: SwarmBus) -> None:
    for k in range(MAX_COMMANDS_PER_TAKE + 5):
        bus.session.put(SwarmKeys("unitbus").cmd(), encode_command(Command.HOLD, str(k), 5.0))
    inbox = _take_until(bus, lambda i: i.rejects["reject_excess_commands"] == 5)
    assert [c.id for c in inbox.commands] == [str(k) for k in range(MAX_COMMANDS_PER_TAKE)]
    assert inbox.rejects["reject_excess_commands"] == 5


def test_bus_refuses_to_publish_another_vehicles_state(bus: SwarmBus) -> None:
    with pytest.raises(ValueError):
        bus.publish_state(_state(2))
    with pytest.raises(ValueError):
        bus.publish_state(_state(1)._replace(waypoint=70000))


def test_watcher_rejects_a_malformed_key_and_bad_statuses() -> None:
    keys = SwarmKeys("unitwatch")
    with SwarmWatcher("unitwatch", [], security=ZenohSecurity(mode="plain")) as w:
        put = w.session.put
        put("swarm/unitwatch/state/x", codec.encode(_state(5)))  # was decoded without id check
        put(keys.state(6), codec.encode(_state(6)))
        put(keys.status(6), _status(vehicle=6).to_json())
        put(keys.status(7), _status(vehicle=6).to_json())  # id differs from the key
        put(keys.status(8), b"{")
        deadline = time.monotonic() + 3.0
        heard: list[int] = []
        while time.monotonic() < deadline and not (heard and len(w.statuses) and w.counters):
            heard += [h.msg.vehicle for h in w.poll()]
            time.sleep(0.02)
        time.sleep(0.1)
        heard += [h.msg.vehicle for h in w.poll()]
        assert heard == [6]
        assert w.statuses == {6: _status(vehicle=6)}
        assert w.status[6]["last_command_id"] == "17f"
        assert dict(w.counters) == {
            "reject_key": 1,
            "reject_status_key": 1,
            "reject_status_json": 1,
        }
        sent = w.send("land", 6)
        assert w.acknowledged(sent) == set()
        with pytest.raises(ValueError):
            w.send("takeoff")


def test_polled_states_are_decoded_once_and_kept_for_the_take(bus: SwarmBus) -> None:
    keys = SwarmKeys("unitbus")
    _take_until(bus, lambda i: 1 in i.alive)
    bus.session.put(keys.state(3), b"x")  # counted once, in the take
    bus.session.put(keys.state(2), codec.encode(_state(2, 1, SURPRISED)))
    bus.session.put(keys.urgent(2), codec.encode(_state(2, 1, SURPRISED)))  # wakes: all arrived
    deadline = time.monotonic() + 5.0
    polled: list[StateMsg] = []
    while not polled and time.monotonic() < deadline:  # the wake-up says a state arrived
        assert select.select([bus.wake_fd()], [], [], 5.0)[0] == [bus.wake_fd()]
        polled = bus.poll_states()
    assert [(m.vehicle, m.seq) for m in polled] == [(2, 1)] and polled[0].surprise
    assert select.select([bus.wake_fd()], [], [], 0.05)[0] == []  # drained: asleep again
    assert bus.poll_states() == []  # nothing new since
    bus.session.put(keys.state(2), codec.encode(_state(2, 2)))
    inbox = _take_until(bus, lambda i: bool(i.states))
    assert [(m.vehicle, m.seq) for m in inbox.states] == [(2, 2)]  # the newest per sender
    assert inbox.rejects == {"reject_size": 1}
    assert bus.take().states == []


def test_our_own_state_never_wakes_us(bus: SwarmBus) -> None:
    keys = SwarmKeys("unitbus")
    _take_until(bus, lambda i: 1 in i.alive)
    bus.publish_state(_state(1, 1), urgent=True)  # our session delivers it back to us
    assert select.select([bus.wake_fd()], [], [], 0.3)[0] == []  # no wake-up, no look
    bus.session.put(keys.urgent(2), codec.encode(_state(2, 1, SURPRISED)))  # a neighbour's does
    assert select.select([bus.wake_fd()], [], [], 5.0)[0] == [bus.wake_fd()]
    assert [m.vehicle for m in bus.poll_states()] == [2]


def test_only_a_state_sent_as_urgent_wakes_us(bus: SwarmBus) -> None:
    """A state on its state key never wakes us (it waits in Zenoh's ring for the take or a
    look); the same state sent as urgent as well wakes us, and is polled once."""
    keys = SwarmKeys("unitbus")
    _take_until(bus, lambda i: 1 in i.alive)
    put = bus.session.put
    put(keys.state(2), codec.encode(_state(2, 1)))
    put(keys.state(3), codec.encode(_state(3, 1)))
    assert select.select([bus.wake_fd()], [], [], 0.3)[0] == []
    assert not bus.arrived()
    urgent = codec.encode(_state(2, 2, SURPRISED))
    put(keys.state(2), urgent)
    put(keys.urgent(2), urgent)  # after it, as publish_state sends it
    assert select.select([bus.wake_fd()], [], [], 5.0)[0] == [bus.wake_fd()]
    assert {m.vehicle: m.seq for m in bus.poll_states()} == {2: 2, 3: 1}  # all that arrived
    assert select.select([bus.wake_fd()], [], [], 0.05)[0] == []
    put(keys.urgent(4), codec.encode(_state(4, 1)))  # an urgent copy that overtook its state
    put("swarm/unitbus/urgent/x", codec.encode(_state(5)))  # malformed key: counted
    assert select.select([bus.wake_fd()], [], [], 5.0)[0] == [bus.wake_fd()]
    assert [m.vehicle for m in bus.poll_states()] == [4]
    inbox = bus.take()
    assert sorted(m.vehicle for m in inbox.states) == [2, 3, 4]
    assert inbox.rejects == {"reject_key": 1}


def test_a_ring_copy_its_urgent_copy_overtook_is_a_duplicate_not_a_replay(bus: SwarmBus) -> None:
    """The urgent copy (a callback) can be taken a drain before the same bytes on the state
    key (the ring): that copy counted once as ``replayed``. Now it is dropped as a duplicate;
    a replay of an older state, or of the same bytes once more, still reaches the table and
    is refused as ``replayed``."""
    keys = SwarmKeys("unitbus")
    put = bus.session.put
    table = NeighbourTable(own_id=1, stale_after=10.0)
    _take_until(bus, lambda i: 1 in i.alive)
    old, new = codec.encode(_state(2, 1)), codec.encode(_state(2, 2, SURPRISED))
    put(keys.state(2), old)
    (first,) = _take_until(bus, lambda i: bool(i.states)).states
    assert table.admit(first) is None
    put(keys.urgent(2), new)  # the urgent copy first ...
    assert select.select([bus.wake_fd()], [], [], 5.0)[0] == [bus.wake_fd()]
    (urgent,) = bus.poll_states()
    assert urgent.seq == 2 and table.admit(urgent) is None
    assert bus.take().states == [urgent]  # polled states are kept for the take
    put(keys.state(2), new)  # ... then its ring copy, a drain later
    deadline = time.monotonic() + 3.0
    states = []
    while not states and getattr(bus, "urgent_duplicates", 0) == 0:  # it came, either way
        assert time.monotonic() < deadline
        time.sleep(0.02)
        states += bus.take().states
    assert [table.admit(m) for m in states] == []  # before: ["replayed"]
    assert bus.urgent_duplicates == 1
    for replay in (old, new):  # an older state, then the same bytes again
        put(keys.state(2), replay)
        (again,) = _take_until(bus, lambda i: bool(i.states)).states
        assert table.admit(again) == "replayed"
    assert table.counters["replayed"] == 2 and bus.urgent_duplicates == 1
    # The other order: the ring copy taken, a drain, then its urgent copy alone.
    newer = codec.encode(_state(2, 3, SURPRISED))
    put(keys.state(2), newer)
    (ring,) = _take_until(bus, lambda i: bool(i.states)).states
    assert table.admit(ring) is None
    put(keys.urgent(2), newer)
    assert select.select([bus.wake_fd()], [], [], 5.0)[0] == [bus.wake_fd()]
    assert bus.poll_states() == [] and bus.take().states == []  # before: "replayed"
    assert bus.urgent_duplicates == 2 and table.counters["replayed"] == 2


def test_an_urgent_state_is_published_on_both_keys(bus: SwarmBus) -> None:
    keys = SwarmKeys("unitbus")
    heard: list[str] = []
    subs = [
        bus.session.declare_subscriber(keys.every(kind), lambda s: heard.append(str(s.key_expr)))
        for kind in ("state", "urgent")
    ]
    bus.publish_state(_state(1, 1))
    bus.publish_state(_state(1, 2, SURPRISED), urgent=True)
    deadline = time.monotonic() + 3.0
    while len(heard) < 3 and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.1)
    # each subscriber's callbacks run on a thread of its own: no order between the keys
    assert sorted(heard) == sorted([keys.state(1), keys.state(1), keys.urgent(1)])
    for sub in subs:
        sub.undeclare()


class _Payload:
    """A sample's payload of ``size`` bytes that records whether it was copied."""

    def __init__(self, size: int) -> None:
        self.size, self.copied = size, False

    def __len__(self) -> int:
        return self.size

    def to_bytes(self) -> bytes:
        self.copied = True
        return bytes(self.size)


def test_a_command_longer_than_any_is_counted_and_never_copied(bus: SwarmBus) -> None:
    """A copy of 64 MiB took 54 ms, under the lock the tick's take waits on (16 a take)."""
    huge = _Payload(64 << 20)
    bus._on_command(type("Sample", (), {"payload": huge})())
    bus.session.put(SwarmKeys("unitbus").cmd(), encode_command(Command.HOLD, "ok", 5.0))
    inbox = _take_until(bus, lambda i: bool(i.commands))
    assert not huge.copied
    assert [c.id for c in inbox.commands] == ["ok"]
    assert inbox.rejects["reject_command"] == 1
