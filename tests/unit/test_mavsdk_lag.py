"""The MAVSDK driver fills ``telemetry.lag`` from the positions' own boot-time stamps, as
the pymavlink driver does (:mod:`companion.autopilot.report_lag`); no MAVSDK server runs."""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Any

import pytest

from companion.autopilot.mavsdk_driver import MavsdkDriver
from companion.config import AutopilotConfig


class _Tel:
    """MAVSDK's Telemetry plugin, as far as :meth:`MavsdkDriver.poll` reads it."""

    def __getattr__(self, name: str) -> Any:
        if name.startswith("set_rate_"):
            return lambda *_: None
        raise AttributeError(name)

    def position(self) -> Any:
        return SimpleNamespace(latitude_deg=47.0, longitude_deg=8.0, absolute_altitude_m=400.0)

    def velocity_ned(self) -> Any:
        return SimpleNamespace(north_m_s=0.0, east_m_s=0.0, down_m_s=0.0)

    def armed(self) -> bool:
        return False

    def landed_state(self) -> int:
        return 1

    def flight_mode(self) -> Any:
        return None

    def gps_info(self) -> Any:
        return SimpleNamespace(fix_type=3, num_satellites=10)

    def battery(self) -> Any:
        return SimpleNamespace(voltage_v=16.0, remaining_percent=90.0)

    def health(self) -> Any:
        return SimpleNamespace(is_armable=True, is_global_position_ok=True)


class _System:
    def autopilot_type(self) -> Any:
        return SimpleNamespace(name="PX4")

    def is_connected(self) -> bool:
        return False  # no failsafe round, no stream requests: only the snapshot


def _stamped(ms: int) -> Any:
    return SimpleNamespace(fields_json=json.dumps({"time_boot_ms": ms}))


def test_lag_is_the_newest_positions_excess_over_the_usual_latency() -> None:
    now = [100.0]
    d = MavsdkDriver(AutopilotConfig(url="udpin:127.0.0.1:30001"), clock=lambda: now[0])
    d._sdk, d._system, d._tel = object(), _System(), _Tel()
    for k in range(5):  # on time: 0.05 s after each stamp
        now[0] = 100.05 + 0.1 * k
        d._on_stamped(_stamped(1000 + 100 * k), None)
    d.poll()
    assert d.telemetry.lag == pytest.approx(0.0, abs=1e-9)
    now[0] = 100.05 + 0.1 * 5 + 0.4  # the next one 0.4 s later than usual
    d._on_stamped(_stamped(1500), None)
    d.poll()
    # less the floor's allowed rise over the 0.5 s since the last (FLOOR_RISE 0.1 s per s)
    assert d.telemetry.lag == pytest.approx(0.4 - 0.05, abs=1e-6)
