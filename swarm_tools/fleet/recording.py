"""A flight recording: every vehicle's state and mission state over time, in a folder.

Files (all read directly by pandas or numpy):

* ``states.csv``: one row per vehicle per sample (at ``record_rate``), columns
  ``t`` (s since recording start, recorder's monotonic clock), ``vehicle``, ``seq``,
  ``north, east, down`` (m, swarm frame), ``v_north, v_east, v_down`` (m/s), ``s``
  (m along the path), ``waypoint``, ``phase`` (0 form, 1 transit, 2 arrived), ``flags``
  (bit 0 formed, 1 armed, 2 offboard), ``state`` (the daemon's state, e.g. ``transit``);
* ``events.csv``: ``t, vehicle, state, reason``: each change of a daemon's state, each
  fault of its process seen by the launcher (``state`` ``died``, ``restarted`` or
  ``gave_up``; ``reason`` e.g. ``killed by SIGKILL (-9); restart in 1 s``), and each re-open
  of its Zenoh session (``state`` ``zenoh_reopen``, one row per re-open, when its status
  (2 Hz) first showed it: its ``zenoh_reopens`` rose; those before a vehicle's first status
  are not rows, its last status counts them);
* ``sensed.csv``: ``t, vehicle, obstacle, seen``: the first time each vehicle was heard
  sharing each sensed obstacle on ``swarm/<s>/sensed/<id>`` (``seen``: the sighting's UNIX
  time it carried); only a header without sensing;
* ``meta.json``: swarm, vehicles, radius, v_max, comm_range, safety_distance, mission
  (path spec), thresholds, start time (UTC) and, at the end, when the flight ended
  (``ended_t``, before the daemons were stopped), each vehicle's last status and the sensed
  obstacles heard (``sensed_obstacles``: geometry, who shared one first, who knew it).

``pandas.read_csv("states.csv")`` or
``numpy.genfromtxt("states.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")``.

A recording is diagnostic: a full disk, a read-only or removed mount or an I/O error while
writing stops the recording (logged once, :attr:`Recorder.failed` says why), never the
flight; the watcher is still drained, so the launcher goes on seeing the swarm.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import IO, Any

import numpy as np

from companion.mission.spec import MissionSpec
from swarm_tools.fleet.recording_check import checked_meta, checked_table
from swarm_tools.fleet.watcher import SwarmWatcher
from swarm_tools.formation_sim.config import Thresholds

log = logging.getLogger("fleet")

STATE_COLUMNS = [
    "t",
    "vehicle",
    "seq",
    "north",
    "east",
    "down",
    "v_north",
    "v_east",
    "v_down",
    "s",
    "waypoint",
    "phase",
    "flags",
    "state",
]


SENSED_COLUMNS = ["t", "vehicle", "obstacle", "seen"]
FAULT_STATES = ("died", "restarted", "gave_up")  # events.csv states written by the launcher
REOPEN_EVENT = "zenoh_reopen"  # events.csv state: a vehicle's Zenoh session re-opened
MAX_REOPEN_ROWS = 16  # rows per vehicle per sample (a status's count is the network's word)


def cell(text: str) -> str:
    """Free text (a vehicle's state or reason, a launcher's detail) as one plain CSV cell:
    the reader (:func:`_read_csv`) splits on every comma and line, without CSV quoting, so
    commas become ``;``, quotes ``'`` and control characters spaces. Before, one status
    whose state held a comma or whose reason held a line break (a vehicle may say anything
    in its own status) made the whole recording unreadable to ``swarm report``."""
    text = text.replace(",", ";").replace('"', "'")
    return "".join(c if c.isprintable() else " " for c in text)


class Recorder:
    """Writes what a :class:`SwarmWatcher` hears into a recording folder."""

    def __init__(self, watcher: SwarmWatcher, folder: FsPath, meta: dict[str, Any]) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self.watcher = watcher
        self.meta = {**meta, "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        self.t0 = time.monotonic()
        self.rows = 0
        self._states: IO[str] = open(folder / "states.csv", "w", newline="")  # noqa: SIM115
        self._events: IO[str] = open(folder / "events.csv", "w", newline="")  # noqa: SIM115
        self._sensed: IO[str] = open(folder / "sensed.csv", "w", newline="")  # noqa: SIM115
        self._state_csv = csv.writer(self._states)
        self._event_csv = csv.writer(self._events)
        self._state_csv.writerow(STATE_COLUMNS)
        self._event_csv.writerow(["t", "vehicle", "state", "reason"])
        self._sensed_csv = csv.writer(self._sensed)
        self._sensed_csv.writerow(SENSED_COLUMNS)
        self._written_seq: dict[int, int] = {}
        self._last_state: dict[int, str] = {}
        self._reopens: dict[int, int] = {}  # vehicle → its status's zenoh_reopens, last seen
        self.failed: str | None = None  # why recording stopped (None: it did not)
        self._write_meta()

    def sample(self) -> None:
        """Drain the watcher; write the newest state of every vehicle heard since last time
        (once writing failed, only drain it)."""
        self.watcher.poll()
        if self.failed is None:
            try:
                self._write_sample()
            except (OSError, ValueError) as err:
                self._fail(err)

    def _fail(self, err: Exception) -> None:
        self.failed = str(err) or type(err).__name__
        log.warning("fleet: recording %s stopped: %s; the flight goes on", self.folder, self.failed)
        for f in (self._states, self._events, self._sensed):
            with contextlib.suppress(OSError, ValueError):
                f.close()

    def _write_sample(self) -> None:
        now = time.monotonic()
        t = round(now - self.t0, 3)
        statuses = self.watcher.statuses
        for vid, st in sorted(statuses.items()):
            state = cell(st.state)
            if self._last_state.get(vid) != state:
                self._last_state[vid] = state
                self._event_csv.writerow([t, vid, state, cell(st.reason)])
            self._reopened(t, vid, st.zenoh_reopens)
        for vid, heard in sorted(self.watcher.latest.items()):
            m = heard.msg
            if self._written_seq.get(vid) == m.seq:
                continue
            self._written_seq[vid] = m.seq
            self._state_csv.writerow([
                round(heard.received - self.t0, 3), vid, m.seq,
                *(round(x, 3) for x in (*m.pos, *m.vel, m.s)),
                m.waypoint, m.phase, m.flags, self._last_state.get(vid, ""),
            ])  # fmt: skip
            self.rows += 1
        for e in self.watcher.sensed_learnt():
            t_e = round(max(0.0, e.t - self.t0), 3)
            self._sensed_csv.writerow([t_e, e.vehicle, e.obstacle, round(e.seen, 3)])
        self._states.flush()
        self._events.flush()
        self._sensed.flush()

    def _reopened(self, t: float, vid: int, count: int) -> None:
        """One ``zenoh_reopen`` row per re-open the vehicle's status newly counts (a count
        that fell is a restarted daemon's, counting again from 0)."""
        before = self._reopens.get(vid)
        self._reopens[vid] = count
        if before is None:  # its first status: what it counts happened before we heard it
            return
        new = count - before if count >= before else count
        for k in range(min(new, MAX_REOPEN_ROWS)):
            nth = count - new + k + 1
            self._event_csv.writerow([t, vid, REOPEN_EVENT, f"{nth} since its daemon started"])

    def fault(self, t: float, vehicle: int, kind: str, detail: str) -> None:
        """A launcher event about ``vehicle``'s process, at monotonic time ``t``."""
        when = round(max(0.0, t - self.t0), 3)
        if self.failed is None:
            try:
                self._event_csv.writerow([when, vehicle, cell(kind), cell(detail)])
                self._events.flush()
            except (OSError, ValueError) as err:
                self._fail(err)

    def _write_meta(self, final: dict[str, Any] | None = None) -> None:
        meta = {**self.meta, **(final or {}), **({"failed": self.failed} if self.failed else {})}
        # Written beside it, then renamed over it: a launcher killed inside the rewrite at
        # the end leaves the meta.json of the start whole, never a cut one.
        target = self.folder / "meta.json"
        part = self.folder / "meta.json.part"
        try:
            part.write_text(json.dumps(meta, indent=2))
            os.replace(part, target)
        except OSError as err:
            if self.failed is None:
                self._fail(err)

    def mark_end(self, outcome: dict[str, Any] | None = None) -> None:
        """The flight is over (before the daemons are stopped): reports end here, and say
        the launcher's ``outcome`` (success, reason, interrupted) where given."""
        self.meta["ended_t"] = round(time.monotonic() - self.t0, 3)
        if outcome is not None:
            self.meta["outcome"] = outcome
        self.meta["final_status"] = self._final_status()
        self.meta["sensed_obstacles"] = self._sensed_obstacles()

    def _final_status(self) -> dict[str, dict[str, Any]]:
        return {str(k): st.to_dict() for k, st in sorted(self.watcher.statuses.items())}

    def _sensed_obstacles(self) -> list[dict[str, Any]]:
        return [o.to_json(time.time()) for o in self.watcher.sensed]

    def close(self) -> None:
        self.meta.setdefault("final_status", self._final_status())
        self.meta.setdefault("sensed_obstacles", self._sensed_obstacles())
        for f in (self._states, self._events, self._sensed):
            try:
                f.close()  # its last buffer is written here
            except (OSError, ValueError) as err:
                if self.failed is None:
                    self._fail(err)
        self._write_meta({"rows": self.rows})


def meta_for(
    swarm: str, vehicles: int, law: Any, mission: MissionSpec, thresholds: Thresholds, rate: float
) -> dict[str, Any]:
    """What a report needs to know besides the states."""
    return {
        "swarm": swarm,
        "vehicles": vehicles,
        "radius_m": law.radius,
        "v_max_mps": law.v_max,
        "comm_range_m": law.comm_range,
        "safety_distance_m": law.safety_distance,
        "mission": mission.model_dump(mode="json"),
        "thresholds": thresholds.model_dump(mode="json"),
        "record_rate_hz": rate,
    }


@dataclass(frozen=True)
class Recording:
    """A loaded recording: the state rows (a numpy structured array), events and meta."""

    states: np.ndarray
    events: np.ndarray
    meta: dict[str, Any]
    sensed: np.ndarray | None = None  # sensed.csv's rows (None: a recording without it)

    @property
    def mission(self) -> MissionSpec:
        return MissionSpec.model_validate(self.meta["mission"])

    @property
    def thresholds(self) -> Thresholds:
        return Thresholds.model_validate(self.meta["thresholds"])


_STATE_NUMBERS = ("t", "north", "east", "down", "v_north", "v_east", "v_down", "s")
_STATE_WHOLE = ("vehicle", "seq", "waypoint", "phase", "flags")


def load(folder: FsPath) -> Recording:
    """Read a recording folder (raises FileNotFoundError or ValueError if it is not one:
    :mod:`~swarm_tools.fleet.recording_check`)."""
    meta_json = folder / "meta.json"
    try:
        meta = checked_meta(json.loads(meta_json.read_text()), meta_json)
    except RecursionError:
        raise ValueError(f"{meta_json}: JSON nested less deeply") from None
    except json.JSONDecodeError as err:  # cut short (a writer killed), edited
        raise ValueError(f"{meta_json}: JSON ({err})") from None
    states = _read_csv(folder / "states.csv", _STATE_NUMBERS, _STATE_WHOLE)
    events = _read_csv(folder / "events.csv", ("t",), ("vehicle",))
    if states.size == 0:
        raise ValueError(f"{folder / 'states.csv'}: no state was recorded")
    sensed_csv = folder / "sensed.csv"
    sensed = None
    if sensed_csv.exists():
        sensed = _read_csv(sensed_csv, ("t", "seen"), ("vehicle", "obstacle"))
    return Recording(states, events, meta, sensed)


def _read_csv(path: FsPath, numeric: tuple[str, ...], whole: tuple[str, ...]) -> np.ndarray:
    """The table in ``path``, its columns checked (:func:`checked_table`); a last row cut
    short (the disk filled, the writer was killed) is left out, as it has too few columns
    to read."""
    text = path.read_text(encoding="utf-8", errors="replace")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    if not text:  # not even a header (as numpy reads it, with a warning)
        return np.array([])
    try:
        with warnings.catch_warnings():  # a header-less table is judged below, not warned of
            warnings.simplefilter("ignore", UserWarning)
            data = np.genfromtxt(
                io.StringIO(text), delimiter=",", names=True, dtype=None, encoding="utf-8",
                ndmin=1,
            )  # fmt: skip
    except (IndexError, TypeError) as err:  # no header, or a column numpy cannot type
        raise ValueError(f"{path}: a table with a header ({err})") from None
    return checked_table(np.atleast_1d(data), path, numeric, whole)
