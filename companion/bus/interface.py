"""What the daemon needs of the swarm bus: one decoded inbox per tick, and two publishers.

:class:`~companion.bus.zenoh_bus.SwarmBus` implements :class:`Bus` over Zenoh; unit tests
pass a fake. Everything in an :class:`Inbox` is already decoded and validated: what could
not be is only counted in ``rejects``.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

from companion.bus.codec import StateMsg
from companion.mission.sensing import Sensed
from companion.mission.states import Command

if TYPE_CHECKING:  # the vocabulary imports OperatorCommand from here
    from companion.bus.vocabulary import Status


@dataclass(frozen=True)
class OperatorCommand:
    """An operator's command as received: what, the id its acknowledgement echoes, and the
    wall-clock time (UNIX s) after which it must not be obeyed."""

    command: Command
    id: str
    expires: float = math.inf


@dataclass(frozen=True)
class Inbox:
    """Everything heard since the last tick."""

    states: list[StateMsg] = field(default_factory=list)  # newest per sender, valid
    commands: list[OperatorCommand] = field(default_factory=list)  # in arrival order
    alive: frozenset[int] = frozenset()  # vehicles holding a presence token now
    left: frozenset[int] = frozenset()  # vehicles whose token went away since last time
    rejects: Counter[str] = field(default_factory=Counter)  # reason → count, this tick
    sensed: dict[int, list[Sensed]] = field(default_factory=dict)  # sender → what it shares
    # States of unknown age (drained after the daemon stalled): sender → the receiver's
    # monotonic time they are taken to have arrived (``companion.bus.drain_clock``).
    unknown_age: dict[int, float] = field(default_factory=dict)
    # The newest state on our own key from another session: a second daemon under our
    # vehicle id (companion.twins); our own publications are never it.
    twin: StateMsg | None = None
    # Neighbours' states drained since the last take, and those lost on the way before and
    # between them (gaps in each sender's sequence: ``companion.bus.seq_gaps``).
    heard: int = 0
    missed: int = 0


class Bus(Protocol):
    """One vehicle's side of the swarm bus."""

    def take(self) -> Inbox:
        """What arrived since the last call (bounded work, never blocks)."""
        ...

    def poll_states(self) -> list[StateMsg]:
        """States that arrived since the last poll (decoded, valid, the newest per sender),
        kept for the next :meth:`take` as well: the daemon looks at them between ticks."""
        ...

    def arrived(self) -> bool:
        """A state its sender published as urgent waits for :meth:`poll_states` (cheap: no
        system call, no lock)."""
        ...

    def wake_fd(self) -> int | None:
        """A file descriptor readable while a state its sender published as urgent waits for
        :meth:`poll_states` (None: the bus cannot wake the daemon, which then looks at it
        only at its ticks)."""
        ...

    def publish_state(self, msg: StateMsg, urgent: bool = False) -> None:
        """Publish our state; ``urgent``: it may call for a neighbour's early tick, so it
        wakes them (raises ValueError if the wire format cannot carry it)."""
        ...

    def publish_status(self, status: Status) -> None: ...

    def publish_sensed(self, items: list[Sensed]) -> None:
        """Share the sensed obstacles we know (raises ValueError if they cannot be carried)."""
        ...

    def reopen(self) -> bool:
        """Start replacing the session with a new one of the same config, everything declared
        again, without blocking (False: one is under way). Never raises."""
        ...

    def close(self) -> None: ...
