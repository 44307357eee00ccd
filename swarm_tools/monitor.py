"""``swarm monitor``: a live terminal view of the swarm as an operator station hears it.

Per vehicle, units in the headers: whether its liveliness token is up; the daemon's state
and the reason it entered it, from its status; armed and in offboard, from the flags of its
state messages; from its status, the autopilot as the daemon hears it: flight mode, link
(``ok``/``lost``) and s since its heartbeat, battery (V, % remaining), GPS fix type and
satellites; position, altitude (m) and horizontal speed (m/s); the rate (Hz) and age (s)
of its state messages (the health of its Zenoh link); neighbours; progress (m along the
path / the path's length, and the phase); in leader mode its role (``L`` the leader,
``F<hop>`` a follower and its hop index); the vehicles it keeps clear of as obstacles;
rejected messages, loop overruns and Zenoh session re-opens (``reopens``: its status's
``zenoh_reopens``, since its daemon started; docs/reliability.md); the share of its
neighbours' states lost on the way (``lost[%]``: gaps in their sequences, since its daemon
started); and, under its row while
it lasts, ``progress held: <why>``. For the swarm: spacing (gap CV), radius error and
minimum separation. Under the table, with ``--config``, the map's obstacles; and every
sensed obstacle the vehicles shared on ``swarm/<s>/sensed/<id>``: its shape, the vehicle
first heard sharing it, how long ago it was seen, and which vehicles know it.
``--once`` prints one table and exits. A daemon older than these autopilot fields shows
``-`` in them (and ``lost``).

``--web [--port P]`` serves the same view as a live map on 127.0.0.1 instead
(:mod:`swarm_tools.web`): positions, the ring and its target, the path, the geofence,
the map's and the sensed obstacles, the table, and operator commands sent as the operator identity;
the printed URL carries the token every request needs.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any, Protocol

from companion.bus.codec import ARMED, OFFBOARD
from companion.bus.security import ZenohSecurity
from companion.bus.vocabulary import Status
from companion.mission.path import Path
from companion.mission.progress import Phase
from swarm_common.config import cli_number, load_model
from swarm_common.logs import setup_logging
from swarm_tools.fleet.config import FleetRunConfig
from swarm_tools.fleet.progress import summarise
from swarm_tools.fleet.sensed import SensedObstacle, describe, geometry
from swarm_tools.fleet.watcher import Heard, SwarmWatcher
from swarm_tools.security_args import security_arguments, security_from_args
from swarm_tools.web.snapshot import Scene


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="fleet file: swarm, endpoints, path and radius from it")
    p.add_argument("--swarm", default="alpha")
    security_arguments(p, roster=True, required=False)  # with --config: the fleet's
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint (repeatable)")
    p.add_argument("--client", action="store_true", help="connect as a client of a router")
    p.add_argument(
        "--radius", type=cli_number(0, above=True), default=20.0, help="m, without --config"
    )
    p.add_argument("--rate", type=cli_number(0.01, 100), default=2.0, help="refreshes per second")
    p.add_argument("--once", action="store_true", help="print one view after --wait s, exit")
    p.add_argument(
        "--wait", type=cli_number(0, 3600), default=2.0, help="s to listen before --once prints"
    )
    p.add_argument(
        "--duration", type=cli_number(0, above=True), help="s to run (default: until Ctrl-C)"
    )
    p.add_argument("--web", action="store_true", help="serve a live map on 127.0.0.1 instead")
    p.add_argument(
        "--port", type=cli_number(0, 65535, integer=True), default=8470,
        help="--web: the page's port (0: any free one, printed)",
    )  # fmt: skip


class SwarmView(Protocol):
    """What :func:`render` reads of a :class:`SwarmWatcher` (a test passes a fake)."""

    latest: dict[int, Heard]

    @property
    def alive(self) -> set[int]: ...

    @property
    def statuses(self) -> dict[int, Status]: ...


# Every column is one whitespace-free token (``-`` when unknown), the header's too, so
# ``line.split(maxsplit=len(COLUMNS) - 1)`` parses a row; the last column is free text.
COLUMNS = (  # (name, width): a positive width right-aligns (numbers), a negative one left
    ("id", 3), ("up", -3), ("state", -10), ("armed", -5), ("offbd", -5), ("mode", -8),
    ("ap", -4), ("ap_age[s]", 9), ("batt[V]", 7), ("batt[%]", 7), ("gps", -6), ("sats", 4),
    ("north[m]", 8),
    ("east[m]", 8), ("alt[m]", 6), ("speed[m/s]", 10), ("rate[Hz]", 8), ("age[s]", 6),
    ("nbrs", 4), ("s/path[m]", 13), ("phase", -7), ("role", -6),
    ("obstacles", -9), ("rej", 4), ("ovr", 4), ("reopens", 7), ("lost[%]", 7),
    ("reason", 0),
)  # fmt: skip
NAMES = tuple(name for name, _ in COLUMNS)
HELD = "progress held:"  # the continuation line under a vehicle whose progress is held


def _text(x: str, limit: int = 200) -> str:
    """A vehicle's free text made safe to print: no control characters (no terminal escape,
    no line of its own), at most ``limit`` characters."""
    return "".join(c if c.isprintable() else "?" for c in x[:limit])


def _token(x: str) -> str:
    """Free text as one cell: printable, without spaces, never empty."""
    return "_".join(_text(x, 20).split()) or "-"


def _role(st: Status) -> str:
    """Leader mode: ``L`` for the leader, ``F<hop>`` for a follower (``F?`` without a fresh
    leader); ``-`` in path mode."""
    if st.role == "leader":
        return "L"
    if st.role == "follower":
        return f"F{st.hop}" if st.hop is not None else "F?"
    return "-"


def _row(cells: list[str]) -> str:
    widths = [w for _, w in COLUMNS]
    padded = [c.rjust(w) if w > 0 else c.ljust(-w) for c, w in zip(cells, widths, strict=True)]
    return " ".join(padded).rstrip()


def _yes(flags: int, bit: int) -> str:
    return "yes" if flags & bit else "no"


GPS_FIX = {  # GPS_FIX_TYPE as one short token
    0: "none", 1: "nofix", 2: "2d", 3: "3d", 4: "dgps", 5: "rtkflt", 6: "rtkfix",
    7: "static", 8: "ppp",
}  # fmt: skip


def autopilot_cells(st: Status | None) -> list[str]:
    """The autopilot's cells as its daemon reports them: mode, link (``ok``/``lost``), s since
    its heartbeat, battery (V, %), GPS fix and satellites; ``-`` for what is not known."""
    if st is None:
        return ["-"] * 7

    def num(x: float | int | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    fix = "-" if st.gps_fix is None else GPS_FIX.get(st.gps_fix, str(st.gps_fix))
    return [
        _token(st.mode) if st.mode else "-", "ok" if st.autopilot_link else "lost",
        num(st.autopilot_age, ".1f"), num(st.battery_v, ".1f"), num(st.battery_pct, ".0f"),
        fix, num(st.gps_sats, "d"),
    ]  # fmt: skip


def _phase(phase: int) -> str:
    try:
        return Phase(phase).name.lower()
    except ValueError:
        return str(phase)


def vehicle_lines(
    vid: int,
    heard: Heard | None,
    st: Status | None,
    alive: bool,
    rate: float,
    path_length: float | None,
    now: float,
) -> list[str]:
    """One vehicle's row (cells in :data:`COLUMNS`' order) and, while its progress is held,
    an indented ``progress held: <reason>`` line."""
    dash = "-"
    cells = [str(vid), "yes" if alive else "no"]
    cells.append(_token(st.state) if st is not None else dash)
    length = f"{path_length:.1f}" if path_length is not None else dash
    if heard is not None:
        m = heard.msg
        cells += [_yes(m.flags, ARMED), _yes(m.flags, OFFBOARD), *autopilot_cells(st)]
        cells += [
            f"{m.pos[0]:.1f}", f"{m.pos[1]:.1f}", f"{-m.pos[2]:.1f}",
            f"{math.hypot(*m.vel[:2]):.1f}", f"{rate:.1f}", f"{max(0.0, now - heard.received):.2f}",
        ]  # fmt: skip
        s, phase = m.s, m.phase
    else:
        cells += [dash] * 2 + autopilot_cells(st) + [dash] * 4 + [f"{rate:.1f}", dash]
        s, phase = (st.s, st.phase) if st is not None else (math.nan, -1)
    cells.append(str(st.neighbours) if st is not None else dash)
    cells.append(f"{s:.1f}/{length}" if math.isfinite(s) else dash)
    cells.append(_phase(phase) if phase >= 0 else dash)
    cells.append(_role(st) if st is not None else dash)
    if st is not None:
        obstacles = ",".join(str(v) for v in st.obstacles) or dash
        cells += [
            obstacles,
            str(sum(st.rejects.values())),
            str(st.overruns),
            str(st.zenoh_reopens),
            dash if (lost := st.missed_share) is None else f"{100 * lost:.1f}",
            _text(st.reason).strip() or dash,
        ]
    else:
        cells += [dash] * 6
    lines = [_row(cells)]
    if st is not None and st.progress_held:
        lines.append(f"    {HELD} {_text(st.progress_held)}")
    return lines


def _ids(vehicles: Sequence[int]) -> str:
    """``0-3,7`` for [0, 1, 2, 3, 7]."""
    runs: list[list[int]] = []
    for v in sorted(vehicles):
        if runs and v == runs[-1][1] + 1:
            runs[-1][1] = v
        else:
            runs.append([v, v])
    return ",".join(str(a) if a == b else f"{a}-{b}" for a, b in runs) or "none"


def obstacle_lines(
    map_obstacles: Sequence[dict[str, Any]], sensed: Sequence[SensedObstacle], wall: float
) -> list[str]:
    """One line per map obstacle and per sensed one (who shared it first, seen how long
    before the UNIX time ``wall``, who knows it)."""
    lines = [f"map obstacle {o['id']}: {describe(o)}" for o in map_obstacles]
    for o in sensed:
        ago = wall - o.seen
        when = f"seen {ago:.1f} s ago" if math.isfinite(ago) else "seen ?"
        lines.append(
            f"sensed obstacle {o.id}: {describe(geometry(o.spec))}; first shared by vehicle "
            f"{o.first_by}, {when}; known to {len(o.known_by)}: {_ids(list(o.known_by))}"
        )
    return lines


def render(
    watcher: SwarmView,
    path: Path | None,
    radius: float,
    rates: dict[int, float],
    now: float | None = None,
    map_obstacles: Sequence[dict[str, Any]] = (),
    sensed: Sequence[SensedObstacle] = (),
    wall: float | None = None,
) -> str:
    """The whole view as text: the swarm's summary line, a header, one row per vehicle,
    then the obstacles (:func:`obstacle_lines`; ``wall``: UNIX time, default now)."""
    now = time.monotonic() if now is None else now
    alive, statuses = watcher.alive, watcher.statuses
    as_dicts = {v: st.to_dict() for v, st in statuses.items()}
    s = summarise(watcher.latest, as_dicts, alive, path, radius, now)
    lines = [s.line(0.0, None).split("] ", 1)[1], "", _row(list(NAMES))]
    length = path.length if path is not None else None
    for vid in sorted(set(watcher.latest) | set(statuses) | alive):
        lines += vehicle_lines(
            vid, watcher.latest.get(vid), statuses.get(vid), vid in alive,
            rates.get(vid, 0.0), length, now,
        )  # fmt: skip
    extra = obstacle_lines(map_obstacles, sensed, time.time() if wall is None else wall)
    return "\n".join([*lines, *(["", *extra] if extra else [])])


def _scene(args: argparse.Namespace) -> tuple[Any, Scene, ZenohSecurity, list[str], bool]:
    """From ``--config`` or the flags: (config or None, scene, security, endpoints, client)."""
    swarm, connect, client = args.swarm, args.connect, args.client
    if not args.config:
        scene = Scene(swarm, args.radius)
        return None, scene, security_from_args(args), connect, client
    cfg = load_model(args.config, FleetRunConfig)
    setup_logging(args, cfg.log_level)
    args.vehicles = args.vehicles or cfg.vehicles
    comp = cfg.companion
    fence = comp.safety.geofence
    shape: dict[str, Any] = {}
    if fence.centre is not None and fence.radius is not None:
        shape = {"centre": list(fence.centre), "radius": fence.radius}
    elif fence.polygon is not None:
        shape = {"polygon": [list(p) for p in fence.polygon]}
    obstacles = [
        {"id": i, **geometry(o)} for i, o in enumerate(comp.mission.obstacles) if not o.sensed
    ]
    scene = Scene(comp.swarm, comp.law.radius, comp.mission.path.build(), shape, obstacles)
    keys_given = args.keys or args.insecure
    sec = security_from_args(args) if keys_given else cfg.security(str(cfg.keys_dir()))
    client = client or cfg.zenoh.topology == "router"
    return cfg, scene, sec, connect or cfg.observer_endpoints(), client


def _web(args: argparse.Namespace, watcher: SwarmWatcher, scene: Scene) -> int:
    from swarm_tools.web.server import serve

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if args.duration:
        threading.Timer(args.duration, stop.set).start()
    serve(watcher, scene, args.port, args.rate, stop, lambda line: print(line, flush=True))
    return 0


def main(args: argparse.Namespace) -> int:
    _, scene, sec, connect, client = _scene(args)
    with SwarmWatcher(scene.swarm, connect, "client" if client else "peer", sec) as watcher:
        if args.web:
            return _web(args, watcher, scene)
        tty = sys.stdout.isatty() and not args.once
        end = time.monotonic() + (args.wait if args.once else args.duration or math.inf)
        counts: dict[int, int] = {}
        last = time.monotonic()
        while True:
            time.sleep(1.0 / args.rate if not args.once else args.wait)
            for heard in watcher.poll():
                counts[heard.msg.vehicle] = counts.get(heard.msg.vehicle, 0) + 1
            now = time.monotonic()
            rates = {v: c / max(now - last, 1e-3) for v, c in counts.items()}
            counts, last = {}, now
            text = render(
                watcher, scene.path, scene.radius, rates, None, scene.obstacles, watcher.sensed
            )
            print(("\x1b[H\x1b[2J" if tty else "") + text, flush=True)
            if now >= end:
                return 0
