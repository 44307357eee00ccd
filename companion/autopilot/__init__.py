"""Drivers that speak to the vehicle's autopilot (PX4 or ArduPilot), one interface
(:class:`~companion.autopilot.interface.Autopilot`), chosen by ``autopilot.driver``:
``pymavlink`` (:class:`MavlinkDriver`, the default) or ``mavsdk`` (:class:`MavsdkDriver`)."""

from __future__ import annotations

import time
from collections.abc import Callable

from companion.autopilot.interface import Autopilot
from companion.config import AutopilotConfig


def make_autopilot(
    cfg: AutopilotConfig, clock: Callable[[], float] = time.monotonic, vehicle: int | None = None
) -> Autopilot:
    """The configured driver for ``vehicle`` (whose id gives the autopilot's default system
    id and the signing key's ``{id}``); MAVSDK is imported only when it is asked for."""
    if cfg.driver == "mavsdk":
        from companion.autopilot.mavsdk_driver import MavsdkDriver

        return MavsdkDriver(cfg, clock)
    from companion.autopilot.mavlink_driver import MavlinkDriver

    return MavlinkDriver(cfg, clock, vehicle=vehicle)
