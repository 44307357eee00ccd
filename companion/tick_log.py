"""One record per tick: what the daemon saw, decided and sent (JSON lines, flushed).

Sampled with ``every`` > 1 (``tick_log_every`` in the config): every N-th tick is written,
and every tick that changes the state or runs early, so no transition is lost."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from companion.diag_file import DiagnosticFile


@dataclass
class TickRecord:
    """A tick, as the tick log and the tests read it."""

    t: float
    state: str
    phase: int
    s: float
    centre_speed: float
    own: list[float] | None  # north, east, down, v_north, v_east, v_down in the swarm frame
    neighbours: list[int] = field(default_factory=list)  # ids the law used
    cmd_law: list[float] | None = None  # the law's velocity, before the safety filter
    cmd_out: list[float] | None = None  # what was sent
    action: str | None = None  # the safety filter's verdict (fly, stop, hold)
    reasons: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)  # what was asked of the autopilot
    progress_held: str | None = None  # why the centre did not move on (in transit)
    obstacles: list[int] = field(default_factory=list)  # vehicles kept clear of, not members
    dur_ms: float = 0.0
    published_early: int = 0
    early: str | None = None  # why this tick ran before its period (an urgent neighbour)
    # The urgent state judged between ticks since the last tick: [its sender's stamp, when
    # we judged it (our clock), the sender] (latency breakdowns: swarm_tools.bench.latency)
    urgent: list[float] | None = None


# json.dumps's, made once (not per tick); a record is flat (numbers, strings, lists of
# them), so there is no cycle to look for
_ENCODER = json.JSONEncoder(separators=(",", ":"), check_circular=False)


class TickLog:
    """Appends records to a file ('' or None: no log), every ``every``-th tick's; a file
    that fails (a full disk) stops the log, never the flight (:mod:`companion.diag_file`)."""

    def __init__(self, path: str | None, every: int = 1) -> None:
        self._file = DiagnosticFile(path, "tick log") if path else None
        self.every = max(1, every)
        self._count = 0  # ticks since the last one written
        self._state: str | None = None  # the state of the last tick seen

    @property
    def enabled(self) -> bool:
        return self._file is not None and self._file.open

    def due(self, state: str, early: bool = False) -> bool:
        """Whether this tick (in ``state``; ``early``: run before its period) is written:
        every ``every``-th, and any that changes the state or runs early. One call a tick."""
        if not self.enabled:
            return False
        changed, self._state = state != self._state, state
        self._count += 1
        if changed or early or self._count >= self.every:
            self._count = 0
            return True
        return False

    def write(self, record: TickRecord) -> None:
        if self._file is not None:
            # The record's fields are flat (numbers, strings, lists of them): its own dict
            # serialises as asdict() would, without asdict's deep copy (a tenth of a tick).
            line = _ENCODER.encode(vars(record)) + "\n"
            self._file.write(line.encode())
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
