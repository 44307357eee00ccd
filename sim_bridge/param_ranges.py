"""Meaningful values of the simulated autopilot parameters a fleet file may override.

The fleet file gives parameters as a free mapping (``params: {COM_OF_LOSS_T: 1.0}``), so
the model cannot type each one: this table does. Ranges follow the PX4 and ArduPilot
parameter references, kept only where a value outside them means nothing (a negative
timeout, a failsafe action that does not exist). A name neither persona knows is refused:
the simulator would otherwise ignore a misspelt failsafe parameter in silence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Range:
    low: float
    high: float
    integer: bool = False
    unit: str = ""


RANGES: dict[str, Range] = {
    # PX4
    "MIS_TAKEOFF_ALT": Range(0.1, 1000.0, unit="m"),
    "COM_OF_LOSS_T": Range(0.01, 60.0, unit="s"),
    "COM_OBL_RC_ACT": Range(0, 7, integer=True),
    "COM_DISARM_LAND": Range(-1.0, 20.0, unit="s; ≤ 0 never"),
    "COM_DISARM_PRFLT": Range(-1.0, 100.0, unit="s; ≤ 0 never"),
    "RTL_RETURN_ALT": Range(0.0, 1000.0, unit="m"),
    "MPC_XY_VEL_MAX": Range(0.01, 50.0, unit="m/s"),
    "MPC_Z_VEL_MAX_UP": Range(0.01, 20.0, unit="m/s"),
    "MPC_Z_VEL_MAX_DN": Range(0.01, 20.0, unit="m/s"),
    "MPC_LAND_SPEED": Range(0.01, 10.0, unit="m/s"),
    "MAV_SYS_ID": Range(1, 255, integer=True),
    # ArduPilot
    "GUID_TIMEOUT": Range(0.01, 60.0, unit="s"),
    "DISARM_DELAY": Range(0, 127, integer=True, unit="s; 0 never"),
    "RTL_ALT": Range(0.0, 300000.0, unit="cm"),
    "LAND_SPEED": Range(1.0, 1000.0, unit="cm/s"),
    "WPNAV_SPEED": Range(1.0, 5000.0, unit="cm/s"),
    "PILOT_SPEED_UP": Range(1.0, 5000.0, unit="cm/s"),
    "FS_GCS_ENABLE": Range(0, 7, integer=True),
    "FS_GCS_TIMEOUT": Range(2.0, 120.0, unit="s"),
    "SYSID_MYGCS": Range(1, 255, integer=True),
    # both
    "SYSID_THISMAV": Range(1, 255, integer=True),
}


def acceptable(name: str, value: float) -> bool:
    """Whether a PARAM_SET of ``name`` to ``value`` is taken: finite, and within its range
    when the table has one (an autopilot refuses the rest and keeps the old value)."""
    r = RANGES.get(name)
    if not math.isfinite(value):
        return False
    return r is None or (r.low <= value <= r.high and (not r.integer or value == int(value)))


def check_params(params: dict[str, float]) -> dict[str, float]:
    """``params`` unchanged if every name is known and every value is in its range."""
    for name, value in params.items():
        r = RANGES.get(name)
        if r is None:
            raise ValueError(f"{name[:40]!r} is not a parameter of either persona")
        unit = f" ({r.unit})" if r.unit else ""
        if not math.isfinite(value) or not r.low <= value <= r.high:
            raise ValueError(f"{name} must be within {r.low:g}..{r.high:g}{unit}, got {value:g}")
        if r.integer and value != int(value):
            raise ValueError(f"{name} must be a whole number, got {value:g}")
    return params
