"""When to re-open our Zenoh session: a vehicle that is present but silent to us only.

After a partition heals, Zenoh has been seen to leave one side deaf to the other for good
(eclipse-zenoh/zenoh#2806: that side keeps the other's liveliness token, never gets its
DELETE, and no data arrives, while data flows the other way). Whatever the cause, a fresh
session heals it. The signs, per tick (pure: the caller passes the time):

- the vehicle was heard (a state arrived) since it took its token, and still holds it;
- it has sent no state for ``reopen_after`` s, although a companion with a position
  publishes one every tick;
- at least one other vehicle was heard within ``fresh`` s: our own network works.

The other side of the same split: a vehicle whose states keep arriving while it holds no
token for ``reopen_after`` s. Its token reaches us with its states over one transport, so
states without a token mean our session lost its declarations (in #2806 this is the side
that re-dialed: it hears the other, the other does not hear it). A re-open heals that side
too, so the split mends from whichever end notices first.

Not signs: a frozen or killed companion loses its token within the lease (2 s by default,
less than ``reopen_after``), so it is forgotten here; a companion still connecting holds a
token but never published, so it was never heard. A vehicle whose token went away stays a
ghost (:mod:`companion.ghosts`), whatever others hear of it: from one side a lost token
looks like a dead vehicle, and a re-open per death would make every companion drop its
links whenever one vehicle dies; if its states come back, the ghost ends.

Two vehicles (or a swarm down to two): nobody else can vouch for our network, so the one
other vehicle, still holding its token, must have been silent for ``alone_after`` s
(``ALONE_FACTOR`` × ``reopen_after`` by default) and be the only vehicle we know of. A dead or
cut-off peer, and our own network down, all take its token away within the lease, so it is
forgotten first; what is left is a peer whose transport lives while its data does not
(zenoh#2806's side that keeps the token), docs/reliability.md.

Our own stall (SIGSTOP, a long GC, a starved host) is not the others' silence: when two ticks
are more than ``stall_after`` s apart, every clock here moves on by the gap, so silence is
measured over the time we were awake only.

Re-opens are spaced by a back-off (``backoff`` s, doubling to ``max_backoff``), reset once
every present vehicle heard before is heard again.

A re-open that does not bring a vehicle back says its silence is not ours alone: a fresh
session heals the one-sided split of #2806 (measured: heard again within a few seconds), so
a vehicle still silent after ``max_tries`` re-opens blamed on it (or still heard without its
token) is silent to everyone (a valid vehicle that holds its token and publishes nothing, a
stuck or a misbehaving one) and asks for no more until it is heard again (or its token comes).
Without this bound, one such vehicle made every companion of the swarm re-open its session
on the back-off, for as long as it stayed (:attr:`given_up` names it once, for the log).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

MAX_TRIES = 2  # re-opens blamed on one vehicle's silence before it counts as silent to all
MAX_WATCHED = 1024  # vehicles remembered (a flood of made-up ids in plain mode is bounded)
ALONE_FACTOR = 3.0  # × reopen_after: the silence asked of the only other vehicle we know
STALL_AFTER = 1.0  # s between two ticks of ours beyond which the gap is our stall, not silence


class LinkWatch:
    """Says when to re-open the session, and names the silent vehicles."""

    def __init__(
        self,
        own: int,
        reopen_after: float,
        fresh: float,
        backoff: float = 10.0,
        max_backoff: float = 160.0,
        alone_after: float | None = None,
        stall_after: float = STALL_AFTER,
        max_tries: int = MAX_TRIES,
    ) -> None:
        self.own = own
        self.reopen_after = reopen_after  # 0: never re-open
        self.fresh = fresh
        self.alone_after = ALONE_FACTOR * reopen_after if alone_after is None else alone_after
        self.stall_after = stall_after
        self.first_backoff = backoff
        self.max_backoff = max_backoff
        self._heard: dict[int, float] = {}  # vehicle → when its last state arrived
        self._tokenless: dict[int, float] = {}  # vehicle → since when heard without a token
        self._alive: frozenset[int] = frozenset()  # at the last tick
        self._backoff = backoff
        self._next = -math.inf  # no re-open before this
        self._tick = math.nan  # our last tick
        self.max_tries = max_tries
        self._tries: dict[int, int] = {}  # vehicle → re-opens blamed on its current silence
        self._tries_tokenless: dict[int, int] = {}  # vehicle → … on its states without a token
        self.given_up: list[int] = []  # vehicles let go at the last tick (silent to all)
        self.stalls = 0  # ticks that came more than stall_after after the one before

    def _awake(self, now: float) -> None:
        """After our own stall, move every clock on by its length (silence is awake time)."""
        gap, self._tick = now - self._tick, now
        if not gap > self.stall_after:  # also the first tick (NaN)
            return
        self.stalls += 1
        for clocks in (self._heard, self._tokenless):
            for vid in clocks:
                clocks[vid] += gap

    def observe(self, now: float, alive: frozenset[int], heard: Iterable[int]) -> list[int]:
        """Take in one tick: who holds a token, whose states arrived. Returns the silent
        vehicles if the session is to be re-opened now (the back-off starts), else []."""
        self._awake(now)
        self.given_up = []
        last, tries = self._heard, self._tries
        for vid in heard:
            if vid != self.own and (vid in last or len(last) < MAX_WATCHED):
                last[vid] = now
                tries.pop(vid, None)  # heard again: a silence of its own starts afresh
        for vid in self._alive - alive:  # its token went away: heard again first
            last.pop(vid, None)
        self._alive = alive
        for vid in [v for v, t in last.items() if v not in alive and now - t > self.fresh]:
            del last[vid]  # heard without a token, and silent: nothing to watch
        tokenless = self._tokenless
        for vid in [v for v in tokenless if v not in last or v in alive]:
            del tokenless[vid]
        for blamed, still in ((tries, last), (self._tries_tokenless, tokenless)):
            for vid in [v for v in blamed if v not in still]:
                del blamed[vid]  # its token went away (or came): forgotten
        for vid in last:
            if vid not in alive:
                tokenless.setdefault(vid, now)
        if self.reopen_after <= 0:
            return []
        watched = [v for v in last if v in alive]
        cap, tried_tl = self.max_tries, self._tries_tokenless
        silent = sorted(
            v for v in watched if now - last[v] >= self.reopen_after and tries.get(v, 0) < cap
        )
        unannounced = sorted(
            v
            for v, t in tokenless.items()
            if now - t >= self.reopen_after and tried_tl.get(v, 0) < cap
        )
        if not tokenless and all(now - last[v] < self.fresh for v in watched):
            self._backoff, self._next = self.first_backoff, -math.inf  # all heard again
        if not (silent or unannounced) or now < self._next:
            return []
        alone = bool(silent) and len(last) == 1 and now - last[silent[0]] >= self.alone_after
        if not (unannounced or alone) and not any(
            now - t < self.fresh for v, t in last.items() if v not in silent
        ):
            return []  # nobody heard: our own network, not one link (unless it is alone)
        self._next = now + self._backoff
        self._backoff = min(2.0 * self._backoff, self.max_backoff)
        for blamed, named in ((tries, silent), (tried_tl, unannounced)):
            for vid in named:
                blamed[vid] = blamed.get(vid, 0) + 1
                if blamed[vid] == cap:
                    self.given_up.append(vid)
        return sorted(silent + unannounced)
