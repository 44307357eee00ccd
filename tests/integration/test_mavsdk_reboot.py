"""The MAVSDK driver (real MAVSDK) under a simulated autopilot that reboots: what the link set
up (streams, companion-loss parameters) is set up again before it counts as ready."""

from __future__ import annotations

from typing import Any

import pytest

from companion.autopilot.mavsdk_driver import MavsdkDriver
from companion.config import AutopilotConfig
from tests.integration.ports import PortBlock
from tests.integration.sim_helpers import fleet_config, running, wait_for

pytestmark = pytest.mark.integration

REBOOT_S = 1.0


def test_a_reboot_sets_streams_and_failsafe_again(ports: PortBlock) -> None:
    """ArduPilot streams nothing unasked and forgets on a reboot the rates it was asked for;
    the reboot is quicker than MAVSDK's connection timeout, so only the stamps tell."""
    cfg = fleet_config(
        ports, vehicles=1, persona="ardupilot", ports={"gcs_local": None}, reboot_time=REBOOT_S
    )
    with running(cfg) as ft:
        url = f"udpin:127.0.0.1:{ports.api_remote}"
        d = MavsdkDriver(AutopilotConfig(driver="mavsdk", url=url))

        def polled(cond: Any) -> bool:
            d.poll()
            return bool(cond())

        def heard(kind: str, since: float) -> list[Any]:
            recs = ft.call(lambda: ft.fleet.tap.records(vehicle=0, direction="in", msg_type=kind))
            return [r.msg for r in recs if r.sim_time >= since]

        try:
            assert wait_for(lambda: polled(lambda: d.telemetry.ready), 30.0)
            loss_params = {m.param_id for m in heard("PARAM_SET", -1.0)}
            assert loss_params and d.counters["autopilot_rebooted"] == 0
            ft.call(lambda: ft.fleet.inject(0, "reboot", True))
            # The new boot's first moment, as the simulator compares it: what arrived before
            # was dropped unanswered (though the tap records it), what arrived at or after it
            # was answered. Simulated time stands still between steps, so a whole parameter
            # round can arrive at that very moment.
            back = ft.call(lambda: ft.fleet.vehicles[0].autopilot.flight.boot_time)
            assert wait_for(lambda: polled(lambda: not d.telemetry.ready), 10.0), d.counters
            assert wait_for(lambda: polled(lambda: d.telemetry.ready), 30.0), d.counters
            assert d.counters["autopilot_rebooted"] == 1, d.counters
            again = {m.param_id for m in heard("PARAM_SET", back)}
            assert again == loss_params, (again, loss_params)  # the whole round, again
            asked = [m for m in heard("COMMAND_LONG", back) if m.command == 511]
            assert asked, d.counters  # SET_MESSAGE_INTERVAL: the streams asked for again
            positions_at = d.telemetry.received
            assert wait_for(lambda: polled(lambda: d.telemetry.received > positions_at), 5.0)
        finally:
            d.close()
