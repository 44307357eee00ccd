"""Property fuzzing of the pure parsers: hostile input never raises anything but the
parser's own error, and never changes what it must not.

Derandomized with a small fixed budget (fast, reproducible); the coverage-guided campaign
with a larger budget is ``python -m swarm_tools.bench.fuzz_coverage``.
"""

from __future__ import annotations

import math
import random
import struct
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from companion.bus import codec
from companion.bus.vocabulary import FormatError, Status, SwarmKeys, decode_command
from companion.config import CompanionConfig
from sim_bridge.config import FleetConfig
from swarm_common.config import ConfigError, load_model, model_from_mapping
from swarm_common.mavlink_signing import datagram_parser, new_signing
from swarm_tools.bench import fuzz_frames
from swarm_tools.bench.fuzz_harness import DriverHarness, SimHarness
from swarm_tools.bench.fuzz_live import UNSIGNED_KINDS, frame_pools, starved, wrong_actions
from swarm_tools.fleet.config import FleetRunConfig

FUZZ = settings(
    max_examples=150, derandomize=True, deadline=None, database=None,
    suppress_health_check=[HealthCheck.too_slow],
)  # fmt: skip
KEY = bytes(range(1, 33))
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=80),
    lambda kids: (
        st.lists(kids, max_size=5) | st.dictionaries(st.text(max_size=12), kids, max_size=6)
    ),
    max_leaves=20,
)
seeds = st.integers(0, 2**32 - 1)
kinds = st.sampled_from(fuzz_frames.KINDS)


# ------------------------------------------------------------------------- Zenoh side
@FUZZ
@given(st.binary(max_size=700), st.integers(0, 65535))
def test_the_state_codec_refuses_random_bytes_with_a_reason(payload: bytes, vid: int) -> None:
    try:
        codec.decode(payload, vid)
    except codec.PayloadError as err:
        assert err.reason


def _valid_state(vid: int) -> bytes:
    msg = codec.StateMsg(vid, 7, 1, 0.0, (1.0, 2.0, -8.0), (0.5, 0.0, 0.0), 3.0, 0.5, 0, 1, 9)
    return codec.encode(msg)


@FUZZ
@given(st.integers(0, 65535), st.lists(st.tuples(st.integers(0, 55), st.integers(0, 255)),
                                      min_size=1, max_size=6))  # fmt: skip
def test_a_mutated_state_decodes_only_within_its_bounds(vid: int, flips: list[Any]) -> None:
    buf = bytearray(_valid_state(vid))
    for at, value in flips:
        buf[at] = value
    try:
        m = codec.decode(bytes(buf), vid)
    except codec.PayloadError:
        return
    assert m.vehicle == vid and m.phase < 3
    assert all(math.isfinite(x) and abs(x) <= codec.MAX_POSITION_M for x in m.pos)
    assert all(math.isfinite(x) and abs(x) <= codec.MAX_SPEED_MPS for x in m.vel)
    assert 0.0 <= m.s <= codec.MAX_ARC_M and 0.0 <= m.speed <= codec.MAX_SPEED_MPS


@FUZZ
@given(
    st.one_of(st.binary(max_size=1500), JSON.map(lambda j: __import__("json").dumps(j).encode()))
)
def test_commands_and_statuses_raise_only_format_errors(payload: bytes) -> None:
    for parse in (decode_command, Status.from_json):
        try:
            parse(payload)
        except FormatError as err:
            assert err.reason


@FUZZ
@given(JSON)
def test_a_command_of_any_json_shape_is_valid_or_refused(body: Any) -> None:
    import json

    for doc in (body, {"cmd": "hold", "id": "x", "expires": body}, {"cmd": body, "id": body}):
        try:
            c = decode_command(json.dumps(doc).encode())
        except FormatError:
            continue
        assert math.isfinite(c.expires) and 0 < len(c.id) <= 64


@FUZZ
@given(st.text(max_size=40))
def test_a_key_yields_an_id_in_range_or_none(tail: str) -> None:
    keys = SwarmKeys("s")
    for key in (f"swarm/s/state/{tail}", tail, f"swarm/s/alive/{tail}"):
        vid = keys.vehicle_in(key, "state")
        assert vid is None or (0 <= vid <= 65535 and key == keys.state(vid))


# ----------------------------------------------------------------- companion MAVLink
@FUZZ
@given(seeds, st.lists(kinds, min_size=1, max_size=30))
def test_the_driver_survives_any_frame_and_strangers_change_nothing(seed: int, ks: Any) -> None:
    h = DriverHarness()
    d, rng = h.driver, random.Random(seed)
    before = (d.telemetry.armed, d.telemetry.mode, d.telemetry.lat, d.target, d.home_alt)
    for kind in ks:
        h.feed(fuzz_frames.frame(rng, kind, fuzz_frames.ATTACKER_SYSID))  # never raises
    after = (d.telemetry.armed, d.telemetry.mode, d.telemetry.lat, d.target, d.home_alt)
    assert repr(after) == repr(before)  # (repr: NaN equals NaN)
    for kind in ks:  # the autopilot's own id: any value, but never an exception
        h.feed(fuzz_frames.frame(rng, kind, 1))
    assert d.target == 1


# --------------------------------------------------------------------- sim dispatch
@pytest.mark.parametrize("ardupilot", [False, True])
def test_the_sim_survives_any_frame_and_stays_finite(ardupilot: bool) -> None:
    @FUZZ
    @given(seeds, st.lists(kinds, min_size=1, max_size=30), st.booleans())
    def run(seed: int, ks: list[str], signed: bool) -> None:
        h = SimHarness(ardupilot, KEY if signed else None)
        rng = random.Random(seed)
        for kind in ks:
            h.feed(fuzz_frames.frame(rng, kind, 1, KEY))  # asserts never armed, finite
        if signed:  # nothing unsigned or badly signed got through
            assert h.ap.counters["rx"] == 0

    run()


@FUZZ
@given(seeds, st.lists(st.sampled_from(UNSIGNED_KINDS), min_size=1, max_size=30))
def test_frames_sent_to_an_unsigned_sim_never_change_its_mode(seed: int, ks: Any) -> None:
    """The live campaign's contract with signing off (an extreme LAND was obeyed once)."""
    h = SimHarness(airborne=True)
    rng, mode = random.Random(seed), h.ap.mode
    assert mode.value == "offboard" and h.ap.armed
    for kind in ks:
        h.feed(fuzz_frames.frame(rng, kind, 1))
    assert h.ap.mode == mode and h.ap.counters["ack_0"] == 0  # nothing accepted


# --------------------------------------------------------------------------- config
MODELS: list[type[BaseModel]] = [CompanionConfig, FleetConfig, FleetRunConfig]


@FUZZ
@given(text=st.text(max_size=400))
def test_any_config_text_loads_or_is_a_config_error(text: str, tmp_path_factory: Any) -> None:
    path = Path(tmp_path_factory.mktemp("cfg")) / "c.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    for model in MODELS:
        try:
            load_model(path, model)
        except ConfigError as err:
            assert str(err)


@FUZZ
@given(st.dictionaries(st.sampled_from(["vehicles", "law", "mission", "ports", "homes",
                                        "safety", "zenoh", "autopilot", "swarm", "x"]),
                       JSON, max_size=5))  # fmt: skip
def test_any_mapping_validates_or_is_a_config_error(data: dict[str, Any]) -> None:
    for model in MODELS:
        try:
            model_from_mapping(data, model, "fuzz")
        except ConfigError as err:
            assert str(err)


def test_recrc_makes_a_mutated_frame_decode() -> None:
    hb = fuzz_frames.mav.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3)
    buf = bytearray(hb.pack(fuzz_frames._encoder(1)))
    buf[10 + 4] = 7  # HEARTBEAT.type (payload byte 4)
    parse = datagram_parser(new_signing(None, 0)).parse_buffer
    assert parse(bytes(buf))[0].get_type() == "BAD_DATA"
    assert parse(fuzz_frames.recrc(bytes(buf)))[0].type == 7
    assert struct.unpack("<H", fuzz_frames.recrc(bytes(buf))[-2:])


def test_a_param_set_outside_its_range_is_refused_and_the_value_kept() -> None:
    """Finding: PARAM_SET COM_OF_LOSS_T = 1e-45 was taken, and the offboard-loss failsafe
    fired at once; an autopilot refuses a value outside the parameter's range."""
    h = SimHarness(airborne=True)
    enc = fuzz_frames._encoder(255, 190)
    for value in (1e-45, -3e38, 3e38, 0.0):
        h.feed(
            fuzz_frames.mav.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", value, 9).pack(enc)
        )
    assert h.ap.params["COM_OF_LOSS_T"] == 1.0 and h.ap.counters["param_rejected"] == 4
    assert h.ap.mode.value == "offboard"
    h.feed(fuzz_frames.mav.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 2.5, 9).pack(enc))
    assert h.ap.params["COM_OF_LOSS_T"] == 2.5


def test_a_flood_from_many_source_ports_does_not_multiply_what_the_sim_sends() -> None:
    """Finding: every source address was answered for 10 s, so 20,000 spoofed ports meant
    20,000 sends of every frame; at most MAX_PEERS (and the configured remote) now."""
    import asyncio

    from sim_bridge.faults import LinkFaults
    from sim_bridge.link import MAX_PEERS, MavlinkLink
    from sim_bridge.wiretap import WireTap

    loop = asyncio.new_event_loop()
    asyncio.set_event_loop(loop)
    try:
        h = SimHarness()
        link = MavlinkLink(0, "api", h.ap, ("127.0.0.1", 9), WireTap(0), LinkFaults(),
                           lambda: 1.0, random.Random(0))  # fmt: skip
        for port in range(1000, 3000):
            link.datagram_received(b"\x00", ("127.0.0.1", port))
        assert len(link._destinations(1.0)) == MAX_PEERS + 1
        assert ("127.0.0.1", 9) in link._destinations(1.0)
        assert h.ap.counters["peers_evicted"] == 2000 - MAX_PEERS
    finally:
        asyncio.set_event_loop(None)
        loop.close()


def test_the_live_campaigns_unsigned_frames_are_never_flown() -> None:
    """Finding: an extreme setpoint used a finite group (its NaN was in an ignored one), and
    a padded bad_length frame was a valid command to the right system: the short live
    campaign's pools (signing off) must give no accepted setpoint, command or mode."""
    pools = frame_pools([1, 2, 3] * 3, 12_000 // 9, list(UNSIGNED_KINDS), 1)
    for sysid, pool in pools.items():
        h = SimHarness(airborne=True, sysid=sysid)
        mode, taken = h.ap.mode, h.ap.counters["setpoint_accepted"]
        for _, data in pool:
            h.feed(data)
        assert h.ap.mode == mode and h.ap.counters["ack_0"] == 0
        assert h.ap.counters["setpoint_accepted"] - taken == len(pool)  # the harness's hovers


def _fuzz_window(states: list[str], reasons: list[str], drops: int, gap: float,
                 lost: int = 0) -> dict[str, Any]:  # fmt: skip
    return {"states": states, "reasons": reasons, "requests": ["hold"] if "hold" in states
            else [], "max_speed": 1.0, "ticks": 50, "drops": drops, "max_gap_ms": gap,
            "offboard_lost": lost}  # fmt: skip


def test_a_hold_is_right_only_when_its_data_really_went_missing() -> None:
    base = {"companions": [_fuzz_window(["transit"], [], 0, 60.0)], "ring_error_p95": 1.0}

    def wrong(*args: Any, **kw: Any) -> list[str]:
        fuzz = {"companions": [_fuzz_window(*args, **kw)], "ring_error_p95": 9.0}
        return wrong_actions(base, fuzz)

    assert wrong(["transit"], [], 0, 60.0)[0].startswith("ring error")
    moved_on = _fuzz_window(["form", "transit"], [], 0, 60.0)
    moved_on["requests"] = ["enter transit"]  # the formation's own step, seen in a run
    assert wrong_actions(base, {"companions": [moved_on], "ring_error_p95": 1.0}) == []
    moved_on["requests"] = ["land"]
    assert wrong_actions(base, {"companions": [moved_on], "ring_error_p95": 1.0})
    stale = ["own telemetry stale", "holding"]
    assert starved(_fuzz_window(["transit", "hold"], stale, 12, 60.0)) is not None
    assert wrong(["transit", "hold"], stale, 12, 60.0) == []
    assert wrong(["transit", "hold"], stale, 0, 900.0) == []  # its own loop stalled
    assert wrong(["transit", "hold"], [], 40, 60.0, lost=1) == []  # offboard-loss failsafe
    for args in (
        (["transit", "hold"], stale, 0, 60.0),  # stale, yet nothing was lost: wrong
        (["transit", "hold"], [], 40, 60.0),  # a hold with no stale data nor failsafe
        (["transit", "land"], stale, 40, 60.0),  # starvation never lands
        (["transit", "hold"], ["separation", "holding"], 40, 60.0),
    ):
        assert any("entered" in w for w in wrong(*args)), args
