"""Early ticks: which neighbour states are urgent, when an early tick may run, and that the
daemon runs one on its true elapsed time, at most once per period."""

from __future__ import annotations

import threading

import pytest

from companion import daemon as daemon_module
from companion.bus.codec import IN_RING, StateMsg
from companion.bus.interface import Inbox
from companion.config import CompanionConfig
from companion.daemon import Companion
from companion.mission.states import State
from companion.neighbours import Entry
from companion.urgency import (
    LOOK_GAP,
    MIN_SPACING,
    departed,
    early_tick_at,
    next_look,
    urgency,
    watch_window,
)
from tests.unit.companion_fakes import FakeAutopilot, FakeBus, companion
from tests.unit.test_companion_tick import _to_form

OWN = (0.0, 0.0, -10.0)


def _msg(
    north: float, east: float = 0.0, vel: tuple[float, float, float] = (1.0, 0.0, 0.0), *,
    stamp: float = 0.0, seq: int = 1, vehicle: int = 1, boot: int = 7,
) -> StateMsg:  # fmt: skip
    return StateMsg(vehicle, boot, seq, stamp, (north, east, -10.0), vel, 0.0, 0.0, 0, 0, IN_RING)


def test_a_state_where_its_predecessor_predicted_is_not_urgent() -> None:
    prev = _msg(20.0, stamp=1.0)
    assert not departed(_msg(20.05, stamp=1.05, seq=2), prev)
    assert urgency(_msg(20.05, stamp=1.05, seq=2), Entry(prev, 1.0), OWN, 6.0, 3.0) is None


@pytest.mark.parametrize(
    "msg",
    [_msg(21.0, stamp=1.05, seq=2), _msg(20.05, vel=(2.0, 0.0, 0.0), stamp=1.05, seq=2)],
)
def test_a_jump_or_a_velocity_change_departs_from_the_prediction(msg: StateMsg) -> None:
    assert urgency(msg, Entry(_msg(20.0, stamp=1.0), 1.0), OWN, 6.0, 3.0) == "departed"


def test_another_boot_or_an_old_predecessor_predicts_nothing() -> None:
    assert not departed(_msg(30.0, stamp=1.05, boot=8), _msg(20.0, stamp=1.0))
    assert not departed(_msg(30.0, stamp=9.0), _msg(20.0, stamp=1.0))


def test_entering_the_influence_distance_is_urgent_staying_inside_is_not() -> None:
    outside, inside = _msg(7.0, stamp=1.0), _msg(5.0, vel=(1.0, 0, 0), stamp=1.0)
    towards = (-1.0, 0.0, 0.0)
    entering = _msg(5.99, vel=towards, stamp=1.05, seq=2)
    assert urgency(entering, Entry(_msg(6.04, vel=towards, stamp=1.0), 1.0), OWN, 6.0, 3.0) == (
        "near"
    )
    assert urgency(entering, None, OWN, 6.0, 3.0) == "near"
    assert urgency(_msg(5.0, stamp=1.05, seq=2), Entry(inside, 1.0), OWN, 6.0, 3.0) is None
    assert urgency(_msg(7.05, stamp=1.05, seq=2), Entry(outside, 1.0), OWN, 6.0, 3.0) is None
    above = (0.0, 0.0, -20.0)  # far above: not in the way
    assert urgency(entering, None, above, 6.0, 3.0) is None


def test_early_ticks_are_spaced_and_one_per_period() -> None:
    period = 0.05
    assert early_tick_at(10.02, 10.0, False, 10.05, period) == 10.02
    assert early_tick_at(10.001, 10.0, False, 10.05, period) == pytest.approx(
        10.0 + MIN_SPACING * period
    )
    assert early_tick_at(10.02, 10.0, True, 10.05, period) is None  # one already
    assert early_tick_at(10.049, 10.0, False, 10.05, period) is None  # the tick is near
    assert early_tick_at(10.045, 10.0, False, 10.05, period) == 10.045  # 5 ms before it


def _flying(
    vehicle_at: float = 20.0, cfg: CompanionConfig | None = None
) -> tuple[Companion, FakeAutopilot, FakeBus]:
    c = companion(cfg)
    ap, bus = c.autopilot, c.bus
    assert isinstance(ap, FakeAutopilot) and isinstance(bus, FakeBus)
    bus.alive = frozenset({0, 1})
    _to_form(c)
    ap.clock.t += 0.05
    bus.inboxes.append(Inbox([_msg(vehicle_at, stamp=ap.clock.t)], alive=bus.alive))
    c.tick()
    assert c.state is State.FORM and c.table.entry(1) is not None
    return c, ap, bus


def _stop_after(seconds: float) -> threading.Event:
    stop = threading.Event()
    timer = threading.Timer(seconds, stop.set)
    timer.daemon = True
    timer.start()
    return stop


def test_an_urgent_state_between_ticks_calls_an_early_tick_on_its_true_dt(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    c, ap, bus = _flying()
    last = c.last_tick_at
    ap.clock.t = last + 0.02
    bus.arrive(_msg(21.0, stamp=ap.clock.t, seq=2))  # 1 m from its prediction
    why = c._between_ticks(last + c.dt, _stop_after(2.0))
    assert why == "departed"
    steps: list[float] = []
    real = daemon_module.flight_step

    def spy(*args: object, **kw: object) -> object:
        steps.append(args[8])  # type: ignore[arg-type]
        return real(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(daemon_module, "flight_step", spy)
    c.tick(why)
    assert c.table.entry(1) is not None and c.table.entry(1).msg.pos[0] == 21.0  # type: ignore[union-attr]
    ap.clock.t = last + c.dt
    c.tick()  # the periodic tick after it steps over the rest of the period
    ap.clock.t += c.dt
    c.tick()
    assert steps == pytest.approx([0.02, c.dt - 0.02, c.dt])


def test_between_ticks_the_bus_is_looked_at_only_when_a_state_arrives() -> None:
    c, ap, bus = _flying()
    polls = _counted_polls(bus)
    assert c._between_ticks(c.last_tick_at + c.dt, _stop_after(0.3)) is None
    assert polls == []  # no state, no look (the clock stands still: only the stop ends it)
    ap.clock.t = c.last_tick_at + 0.02  # within the window where an early tick can run
    bus.arrive(_msg(20.0, stamp=ap.clock.t, seq=2))  # where it was predicted: not urgent
    assert c._between_ticks(c.last_tick_at + c.dt, _stop_after(0.3)) is None
    assert polls == [1]  # one wake-up, one look, then asleep again


def _counted_polls(bus: FakeBus) -> list[int]:
    polls: list[int] = []
    real = bus.poll_states

    def poll() -> list[StateMsg]:
        polls.append(1)
        return real()

    bus.poll_states = poll  # type: ignore[method-assign]
    return polls


def test_after_a_look_that_found_nothing_urgent_the_next_waits_a_gap() -> None:
    assert next_look(10.0, 0.05) == pytest.approx(10.0 + LOOK_GAP * 0.05)
    assert (1 - 2 * MIN_SPACING) / LOOK_GAP + 1 <= 10  # looks per period at most
    c, ap, bus = _flying()
    looked_at: list[float] = []
    real = bus.poll_states

    def poll() -> list[StateMsg]:
        looked_at.append(ap.clock.t)
        fresh = real()
        if len(looked_at) == 1:  # an urgent state right after a look that found nothing
            bus.arrive(_msg(21.0, stamp=ap.clock.t, seq=3))
        return fresh

    bus.poll_states = poll  # type: ignore[method-assign]
    start = ap.clock.t = c.last_tick_at + 0.02
    bus.arrive(_msg(20.0, stamp=ap.clock.t, seq=2))  # where it was predicted: not urgent
    gap = LOOK_GAP * c.dt
    seen_at: list[list[float]] = []  # what had been looked at when the clock moved on
    timer = threading.Timer(0.2, lambda: (seen_at.append(list(looked_at)),
                                          setattr(ap.clock, "t", start + gap)))  # fmt: skip
    timer.start()
    assert c._between_ticks(c.last_tick_at + c.dt, _stop_after(2.0)) == "departed"
    timer.join()
    assert seen_at == [[start]]  # the clock stood still within the gap: no second look
    assert looked_at == pytest.approx([start, start + gap])  # judged once the gap is over


def test_the_bus_is_not_looked_at_outside_the_early_tick_window() -> None:
    c, ap, bus = _flying()
    polls = _counted_polls(bus)
    opens, closes = watch_window(c.last_tick_at, c.last_tick_at + c.dt, c.dt)
    assert c.last_tick_at < opens < closes < c.last_tick_at + c.dt
    bus.arrive(_msg(21.0, stamp=ap.clock.t, seq=2))  # urgent, but right after the tick
    assert c._between_ticks(c.last_tick_at + c.dt, _stop_after(0.2)) is None
    assert polls == []  # it waits for the window (the clock stands still before it)
    ap.clock.t = opens
    assert c._between_ticks(c.last_tick_at + c.dt, _stop_after(0.2)) == "departed"
    assert polls == [1]  # judged at the window's start, where its early tick would run
    c, ap, bus = _flying()
    polls = _counted_polls(bus)
    ap.clock.t = c.last_tick_at + c.dt * (1 - MIN_SPACING / 2)  # after the window closed
    bus.arrive(_msg(21.0, stamp=ap.clock.t, seq=2))  # too late: the periodic tick takes it
    assert c._between_ticks(c.last_tick_at + c.dt, _stop_after(0.2)) is None
    assert polls == []


def test_no_second_early_tick_in_a_period_nor_when_disabled() -> None:
    c, ap, bus = _flying()
    ap.clock.t = c.last_tick_at + 0.02
    c.tick("departed")
    bus.arrive(_msg(30.0, stamp=ap.clock.t, seq=3))
    assert c._between_ticks(c.last_tick_at + 0.03, _stop_after(0.1)) is None
    c, ap, bus = _flying()
    c.cfg = c.cfg.model_copy(update={"early_tick": False})
    ap.clock.t = c.last_tick_at + 0.02
    bus.arrive(_msg(21.0, stamp=ap.clock.t, seq=2))
    assert c._between_ticks(c.last_tick_at + c.dt, _stop_after(0.1)) is None


def test_the_early_tick_is_counted_and_recorded() -> None:
    c, ap, bus = _flying()
    ap.clock.t = c.last_tick_at + 0.02
    bus.arrive(_msg(21.0, stamp=ap.clock.t, seq=2))
    stop = threading.Event()
    seen: list[str | None] = []
    real_tick = c.tick

    def tick(early: str | None = None) -> None:
        seen.append(early)
        real_tick(early)
        ap.clock.t += 0.02
        if len(seen) >= 2:
            stop.set()

    c.tick = tick  # type: ignore[method-assign]
    c.run(stop)
    assert seen[:2] == [None, "departed"]
    assert c.early_ticks == 1 and c.status().early_ticks == 1
    assert c.counters["urgent_departed"] == 1


def test_the_urgent_state_is_on_the_next_tick_record_only() -> None:
    c, ap, bus = _flying()
    records = []
    c.tick_log.due = lambda *_: True  # type: ignore[method-assign]
    c.tick_log.write = records.append  # type: ignore[method-assign]
    ap.clock.t = c.last_tick_at + 0.02
    bus.arrive(_msg(21.0, stamp=ap.clock.t - 0.003, seq=2))
    assert c._between_ticks(c.last_tick_at + c.dt, _stop_after(2.0)) == "departed"
    c.tick("departed")
    ap.clock.t += 0.03
    c.tick()
    # [the sender's stamp, when it was judged, the sender]: for a latency breakdown
    assert records[0].urgent == pytest.approx([ap.clock.t - 0.033, ap.clock.t - 0.03, 1])
    assert records[1].urgent is None
