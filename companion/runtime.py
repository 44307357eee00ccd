"""Building a real companion: its autopilot driver, its Zenoh bus and its tick log.

Whatever fails while building closes what was already opened, so a bad setting never
leaves a half-started process behind (a Zenoh session holds threads that outlive a
failed constructor and would keep the process from exiting on Ctrl-C).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import ExitStack

from companion.autopilot import make_autopilot
from companion.bus.drain_clock import max_drain_gap
from companion.bus.zenoh_bus import SwarmBus
from companion.config import CompanionConfig
from companion.daemon import Companion
from companion.obeyed_log import ObeyedLog
from companion.observe import CAPACITY, CommandGate
from companion.state_dir import OBEYED, state_dir
from companion.tick_log import TickLog
from companion.wallclock import wall_clock


def build_companion(
    cfg: CompanionConfig, vehicle: int, clock: Callable[[], float] = time.monotonic
) -> Companion:
    """The daemon for ``vehicle`` with its real parts (raises OSError or ValueError)."""
    folder = state_dir(cfg, vehicle)
    with ExitStack() as opened:
        obeyed = ObeyedLog(None if folder is None else folder / OBEYED, CAPACITY)
        gate = CommandGate(
            wall_clock, clock=clock, known=obeyed.load(), remember=obeyed.add, close=obeyed.close
        )
        opened.callback(obeyed.close)
        path = (cfg.tick_log or "").replace("{id}", str(vehicle))
        tick_log = TickLog(path or None, cfg.tick_log_every)
        opened.callback(tick_log.close)
        autopilot = make_autopilot(cfg.autopilot, clock, vehicle)
        autopilot.open()
        opened.callback(autopilot.close)
        bus = SwarmBus(
            cfg.zenoh, cfg.swarm, vehicle, sensed=cfg.mission.sensing is not None,
            max_gap=max_drain_gap(cfg.stale_after, 1.0 / cfg.rate_hz), clock=clock,
        )  # fmt: skip
        opened.callback(bus.close)
        companion = Companion(cfg, vehicle, autopilot, bus, clock, tick_log, gate=gate)
        opened.pop_all()  # built: the daemon closes them from now on
    return companion
