"""When a companion re-opens its Zenoh session: a present vehicle heard before, silent to us
while others are heard (companion.bus.link_watch), spaced by a back-off; and the daemon acts
on it once per back-off."""

from __future__ import annotations

import itertools

import pytest

from companion.bus.codec import StateMsg
from companion.bus.interface import Inbox
from companion.bus.link_watch import MAX_WATCHED, LinkWatch
from companion.config import CompanionConfig, ZenohConfig
from companion.daemon import Companion
from tests.unit.companion_fakes import FakeAutopilot, FakeBus, companion

DT = 0.05
ALL = frozenset({0, 1, 2})


def _watch(reopen_after: float = 5.0) -> LinkWatch:
    return LinkWatch(0, reopen_after, fresh=1.0, backoff=10.0, max_backoff=40.0)


def _fly(
    w: LinkWatch, t0: float, t1: float, heard: set[int], alive: frozenset[int] = ALL
) -> list[tuple[float, list[int]]]:
    """Ticks from t0 to t1 (excluded); the re-opens asked for, with their times."""
    asked = []
    n = round((t1 - t0) / DT)
    for k in range(n):
        t = t0 + k * DT
        silent = w.observe(t, alive, heard)
        if silent:
            asked.append((round(t, 3), silent))
    return asked


def test_a_present_vehicle_heard_then_silent_asks_once_after_reopen_after() -> None:
    w = _watch()
    assert _fly(w, 0.0, 3.0, {1, 2}) == []
    asked = _fly(w, 3.0, 9.0, {2})  # 1 keeps its token, sends nothing
    assert asked == [(3.0 - DT + 5.0, [1])]  # its last state at 2.95 s


def test_never_heard_vehicles_never_ask() -> None:
    """A companion still connecting holds a token and never published."""
    w = _watch()
    assert _fly(w, 0.0, 60.0, {2}) == []


def test_a_lost_token_forgets_the_vehicle_even_if_it_returns_silent() -> None:
    """Frozen or killed: the token goes within the lease; a restart still connecting
    holds a new token and sends nothing: it must be heard again first."""
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    assert _fly(w, 3.0, 3.1, {2}, alive=frozenset({0, 2})) == []  # its token went away
    assert _fly(w, 3.1, 30.0, {2}) == []  # back at once, connecting: never asks


def test_a_silent_vehicle_without_a_token_is_a_ghost_not_a_reopen() -> None:
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    assert _fly(w, 3.0, 30.0, {2}, alive=frozenset({0, 2})) == []


def test_nobody_heard_means_our_network_not_one_link() -> None:
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    assert _fly(w, 3.0, 30.0, set()) == []  # both silent, both hold tokens


def test_a_vehicle_heard_without_a_token_counts_as_heard() -> None:
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    assert _fly(w, 3.0, 9.0, {2}, alive=frozenset({0, 1})) == [(7.95, [1])]


def test_states_without_a_token_ask_after_reopen_after() -> None:
    """The other side of zenoh#2806's split: its states arrive, its token never does."""
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    assert _fly(w, 3.0, 12.0, {1, 2}, alive=frozenset({0, 2})) == [(8.05, [1])]


def test_a_token_back_within_reopen_after_asks_nothing() -> None:
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    _fly(w, 3.0, 6.0, {1, 2}, alive=frozenset({0, 2}))  # 3 s without its token
    assert _fly(w, 6.0, 30.0, {1, 2}) == []


def test_zero_disables() -> None:
    w = _watch(reopen_after=0.0)
    _fly(w, 0.0, 3.0, {1, 2})
    assert _fly(w, 3.0, 60.0, {2}) == []


def test_the_back_off_doubles_to_its_cap() -> None:
    w = LinkWatch(0, 5.0, fresh=1.0, backoff=10.0, max_backoff=40.0, max_tries=99)
    _fly(w, 0.0, 1.0, {1, 2})
    times = [t for t, _ in _fly(w, 1.0, 200.0, {2})]
    gaps = [round(b - a, 3) for a, b in itertools.pairwise(times)]
    assert times[0] == 5.95 and gaps[:4] == [10.0, 20.0, 40.0, 40.0]


def test_the_back_off_resets_when_every_present_vehicle_is_heard_again() -> None:
    w = _watch()
    _fly(w, 0.0, 1.0, {1, 2})
    assert len(_fly(w, 1.0, 17.0, {2})) == 2  # at 5.95 s and 15.95 s (10 s back-off)
    _fly(w, 17.0, 18.0, {1, 2})  # the re-open healed it
    asked = _fly(w, 18.0, 40.0, {2})  # silent again: 5 s after, then 10 s back-off again
    assert [t for t, _ in asked] == [22.95, 32.95]


def test_own_id_and_many_made_up_ids_are_bounded() -> None:
    w = _watch()
    w.observe(0.0, ALL, range(10 * MAX_WATCHED))
    assert len(w._heard) == MAX_WATCHED
    assert 0 not in w._heard
    _fly(w, DT, 2.0 + DT, {2})  # ticking: two ticks 2 s apart would be our own stall
    assert set(w._heard) <= {1, 2}  # the tokenless silent ones are let go


def test_our_own_stall_is_not_the_others_silence() -> None:
    """Woken from SIGSTOP (a GC, a starved host): one stale state in hand, everyone else
    looks silent for the length of our stall; that is not a link to heal."""
    w = _watch()
    assert _fly(w, 0.0, 10.0, {1, 2}) == []
    assert w.observe(16.0, ALL, {2}) == []  # 6 s frozen: only 2's state is in hand
    assert w.stalls == 1
    assert _fly(w, 16.05, 20.0, {1, 2}) == []


def test_after_a_stall_silence_is_counted_over_the_time_we_were_awake() -> None:
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    assert _fly(w, 3.0, 4.0, {2}) == []  # 1 silent from 2.95 s: 1 s awake
    asked = _fly(w, 10.0, 20.0, {2})  # frozen 3.95 → 10.0 (6.05 s), then 1 still silent
    assert len(asked) == 1 and asked[0][1] == [1]
    assert asked[0][0] == pytest.approx(2.95 + 6.05 + 5.0, abs=DT + 1e-6)


def test_slow_ticks_below_the_stall_bound_still_count_as_silence() -> None:
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    asked = [(t, w.observe(t, ALL, {2})) for t in (3.5, 4.4, 5.3, 6.2, 7.1, 8.0, 8.9)]
    assert [t for t, s in asked if s] == [8.0] and w.stalls == 0


PAIR = frozenset({0, 1})


def test_two_vehicles_reopen_after_a_long_silence_of_the_only_other() -> None:
    """Nobody else can vouch for our network: the peer holding its token must be silent
    for alone_after (3 × reopen_after), then the back-off as usual."""
    w = _watch()
    assert w.alone_after == 15.0
    assert _fly(w, 0.0, 3.0, {1}, alive=PAIR) == []
    asked = _fly(w, 3.0, 60.0, set(), alive=PAIR)
    assert [t for t, _ in asked] == [17.95, 27.95] and asked[0][1] == [1]  # then max_tries


def test_two_vehicles_a_peer_that_lost_its_token_or_never_spoke_is_no_reopen() -> None:
    w = _watch()
    _fly(w, 0.0, 3.0, {1}, alive=PAIR)
    assert _fly(w, 3.0, 60.0, set(), alive=frozenset({0})) == []  # dead, or our network down
    assert _fly(w, 60.0, 120.0, set(), alive=PAIR) == []  # back, connecting: never heard


def test_several_silent_vehicles_and_nobody_else_still_mean_our_network() -> None:
    w = _watch()
    _fly(w, 0.0, 3.0, {1, 2})
    assert _fly(w, 3.0, 60.0, set()) == []  # longer than alone_after: still not alone


def test_a_vehicle_silent_to_all_asks_max_tries_re_opens_then_none_until_heard() -> None:
    """A valid vehicle that holds its token and publishes nothing made every companion re-open
    on the back-off for as long as it stayed (a fresh session did not bring it back: its
    silence is not ours alone). Now: max_tries, then it is let go until heard again."""
    w = _watch()
    assert w.max_tries == 2
    _fly(w, 0.0, 3.0, {1, 2})
    given_up = []
    asked = []
    for k in range(round((600.0 - 3.0) / DT)):
        t = 3.0 + k * DT
        if silent := w.observe(t, ALL, {2}):
            asked.append((round(t, 3), silent))
        given_up += [(round(t, 3), v) for v in w.given_up]
    assert asked == [(7.95, [1]), (17.95, [1])]  # ten minutes: two re-opens, not 13
    assert given_up == [(17.95, 1)]  # named once, at its last re-open
    _fly(w, 600.0, 601.0, {1, 2})  # heard again: a new silence is a new case
    assert [t for t, _ in _fly(w, 601.0, 640.0, {2})] == [605.95, 615.95]


def test_states_without_a_token_ask_max_tries_re_opens_until_its_token_comes() -> None:
    w = _watch()
    _fly(w, 0.0, 1.0, {1, 2})
    asked = _fly(w, 1.0, 300.0, {1, 2}, alive=frozenset({0, 2}))
    assert [s for _, s in asked] == [[1], [1]]
    _fly(w, 300.0, 301.0, {1, 2})  # its token came: forgotten
    assert len(_fly(w, 301.0, 400.0, {1, 2}, alive=frozenset({0, 2}))) == 2


def test_each_silent_vehicle_has_its_own_tries() -> None:
    w = _watch()
    everyone = frozenset({0, 1, 2, 3})
    _fly(w, 0.0, 1.0, {1, 2, 3}, alive=everyone)
    first = _fly(w, 1.0, 100.0, {2, 3}, alive=everyone)  # 1 silent to all
    assert [s for _, s in first] == [[1], [1]]
    later = _fly(w, 100.0, 300.0, {2}, alive=everyone)  # then 3 too (1 let go already)
    assert [s for _, s in later] == [[3], [3]]


# ------------------------------------------------------------------- the daemon acting on it
def _state(vid: int, seq: int) -> StateMsg:
    return StateMsg(vid, 1, seq, 0.0, (5.0 * vid, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, 0)


def _run(
    c: Companion, seconds: float, senders: set[int], alive: frozenset[int], seq: list[int]
) -> None:
    bus = c.bus
    assert isinstance(bus, FakeBus)
    for _ in range(round(seconds / DT)):
        seq[0] += 1
        bus.inboxes.append(Inbox(states=[_state(v, seq[0]) for v in senders], alive=alive))
        ap = c.autopilot
        assert isinstance(ap, FakeAutopilot)
        ap.clock.t += DT
        ap.telemetry.received = ap.clock.t
        c.tick()


def test_the_daemon_reopens_once_per_back_off_for_a_silent_member_and_never_for_unheard() -> None:
    cfg = CompanionConfig(zenoh=ZenohConfig(reopen_after=5.0))
    c = companion(cfg)
    bus = c.bus
    assert isinstance(bus, FakeBus)
    alive = frozenset({0, 1, 2, 3})  # 3 holds a token and never publishes (connecting)
    seq = [0]
    _run(c, 2.0, {1, 2}, alive, seq)
    _run(c, 4.0, {2}, alive, seq)  # 1 silent for 4 s: not yet
    assert bus.reopens == 0
    _run(c, 2.0, {2}, alive, seq)  # past 5 s: one re-open
    assert bus.reopens == 1 and c.status().zenoh_reopens == 1
    _run(c, 9.0, {2}, alive, seq)  # within the 10 s back-off: none more
    assert bus.reopens == 1
    _run(c, 2.0, {2}, alive, seq)
    assert bus.reopens == 2 and c.status().zenoh_reopens == 2
    _run(c, 1.0, {1, 2}, alive, seq)  # heard again: nothing more, ever, for 3
    _run(c, 30.0, {1, 2}, alive, seq)
    assert bus.reopens == 2
