"""The ring relay on the wire (version 4) and in the daemon: the slot a neighbour publishes
reaches the same ring code as offline, and ours is published."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from companion.bus import codec
from companion.bus.codec import ARMED, IN_RING, LeadInfo, PayloadError, StateMsg, decode, encode
from companion.bus.interface import Inbox
from companion.config import CompanionConfig
from companion.daemon import Companion
from companion.flight import heard_from
from companion.mission.states import State
from companion.neighbours import Entry
from tests.unit.companion_fakes import FakeAutopilot, FakeBus, companion
from tests.unit.test_companion_tick import _tick, _to_form


def _msg(slot: float | None, vehicle: int = 3, pos: tuple[float, float] = (1.0, 2.0)) -> StateMsg:
    return StateMsg(
        vehicle, 7, 1, 0.0, (*pos, -10.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, ARMED | IN_RING,
        None, slot,
    )  # fmt: skip


# ------------------------------------------------------------------------- wire
def test_version_4_carries_the_slot_and_older_versions_still_decode() -> None:
    raw = encode(_msg(-2.5))
    assert len(raw) == codec.SIZE_SLOT == 60 and raw[0] == codec.VERSION_SLOT
    assert decode(raw, key_vehicle=3).slot == pytest.approx(-2.5)
    assert decode(encode(_msg(math.pi)), key_vehicle=3).slot == pytest.approx(math.pi)
    old = decode(encode(_msg(None)), key_vehicle=3)
    assert old.slot is None and len(encode(_msg(None))) == codec.SIZE
    lead = LeadInfo((0.0, 0.0), (0.0, 0.0), 1, 1, True, 0.0)
    v3 = encode(_msg(0.5)._replace(lead=lead))  # leader mode has no relay: version 3
    assert len(v3) == codec.SIZE_LEAD and decode(v3, key_vehicle=3).slot is None


@pytest.mark.parametrize(
    ("value", "reason"),
    [(math.nan, "non_finite"), (math.inf, "non_finite"), (3.2, "out_of_range"),
     (-7.0, "out_of_range")],
)  # fmt: skip
def test_a_bad_slot_on_the_wire_is_rejected(value: float, reason: str) -> None:
    raw = encode(_msg(0.0))[: codec.SIZE] + struct.pack("<f", value)
    with pytest.raises(PayloadError) as err:
        decode(raw, key_vehicle=3)
    assert err.value.reason == reason


@pytest.mark.parametrize("value", [math.nan, 4.0])
def test_a_bad_slot_is_not_encoded(value: float) -> None:
    with pytest.raises(ValueError):
        encode(_msg(value))


def test_the_version_must_match_the_size_of_a_slot_message() -> None:
    raw = encode(_msg(1.0))
    for wrong in (codec.VERSION, codec.VERSION_LEAD):
        with pytest.raises(PayloadError, match="version"):
            decode(bytes([wrong]) + raw[1:], key_vehicle=3)
    with pytest.raises(PayloadError, match="version"):
        decode(bytes([codec.VERSION_SLOT]) + encode(_msg(None))[1:], key_vehicle=3)
    with pytest.raises(PayloadError, match="size"):
        decode(raw + b"\x00", key_vehicle=3)


# ------------------------------------------------------------------------- daemon
def test_heard_slots_are_nan_where_a_message_has_none() -> None:
    entries = [Entry(_msg(1.25, 1), 0.0), Entry(_msg(None, 2), 0.0)]
    heard = heard_from(entries, 0.0)
    assert heard.slot is not None and heard.slot.shape == (1, 2)
    assert heard.slot[0, 0] == pytest.approx(1.25) and math.isnan(heard.slot[0, 1])
    assert heard_from([Entry(_msg(None, 1), 0.0)], 0.0).slot is None


def _partial_companion() -> tuple[Companion, FakeAutopilot, FakeBus]:
    """A daemon forming on a 20 m ring of 8 it hears only in part (Rc = R)."""
    base = CompanionConfig()
    law = base.law.model_copy(update={"comm_range": base.law.radius})
    c = companion(base.model_copy(update={"law": law}))
    ap, bus = c.autopilot, c.bus
    assert isinstance(ap, FakeAutopilot) and isinstance(bus, FakeBus)
    bus.alive = frozenset(range(8))
    _to_form(c)
    return c, ap, bus


def _neighbour_inbox(bus: FakeBus, slot: float | None) -> Inbox:
    r = CompanionConfig().law.radius
    a = 2 * math.pi / 8
    nbr = _msg(slot, vehicle=1, pos=(r * math.cos(a), r * math.sin(a)))
    return Inbox(states=[nbr._replace(seq=next_seq())], alive=bus.alive)


_seq = iter(range(1, 10_000))


def next_seq() -> int:
    return next(_seq)


def _command_with(slot: float | None) -> tuple[tuple[float, float, float], StateMsg]:
    c, ap, bus = _partial_companion()
    r = CompanionConfig().law.radius
    ap.place(r, 0.0, -c.cfg.formation_altitude)
    _tick(c, _neighbour_inbox(bus, slot))
    assert c.state is State.FORM
    return ap.setpoints[-1], bus.states[-1]


def test_the_daemon_feeds_a_heard_slot_to_the_law_and_publishes_its_own() -> None:
    # The neighbour 45° ahead of us, on its own slot, implies a ring rotation of 0 (our
    # bearing): without a relay, and with a relayed slot agreeing, we hold our place; a
    # relayed slot 30° further on says our slot lies 30° ahead, and the command turns there.
    a = 2 * math.pi / 8
    none, sent = _command_with(None)
    agree, _ = _command_with(a)
    ahead, sent_ahead = _command_with(a + math.radians(30))
    assert np.allclose(none[:2], agree[:2], atol=1e-6)
    assert ahead[1] > agree[1] + 0.1  # east: counter-clockwise from north (from rest)
    for msg in (sent, sent_ahead):
        assert msg.slot is not None and math.isfinite(msg.slot)
        back = decode(encode(msg), key_vehicle=0)
        assert back.slot == pytest.approx(msg.slot, abs=1e-6)
    assert sent.slot == pytest.approx(0.0, abs=1e-6)
    assert sent_ahead.slot > 0.05
