"""The builders read the reported position and velocity as Python floats: every frame is
byte for byte the one built from the numpy values (session 8's builders, copied here)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim_bridge import telemetry
from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.mavlink import mav
from sim_bridge.personas import PERSONAS
from swarm_common.geodesy import GeoPoint


def _global_before(f: Any, enc: Any) -> Any:
    pos, vel = f.reported_pos(), f.reported_vel()
    g = f.geodetic()
    hdg = round(math.degrees(f.state.yaw) * 100) % 36000
    return enc.global_position_int_encode(
        telemetry._time_boot_ms(f), round(g.lat_deg * 1e7), round(g.lon_deg * 1e7),
        round(g.alt_m * 1000), round(-pos[2] * 1000), round(vel[0] * 100), round(vel[1] * 100),
        round(vel[2] * 100), hdg,
    )  # fmt: skip


def _local_before(f: Any, enc: Any) -> Any:
    pos, vel = f.reported_pos(), f.reported_vel()
    return enc.local_position_ned_encode(
        telemetry._time_boot_ms(f), pos[0], pos[1], pos[2], vel[0], vel[1], vel[2]
    )


def _hud_before(f: Any, enc: Any) -> Any:
    vel = f.reported_vel()
    speed = math.hypot(vel[0], vel[1])
    heading = round(math.degrees(f.state.yaw)) % 360
    throttle = 0 if not (f.armed and f.in_air) else min(100, max(0, round(50 - 10 * vel[2])))
    return enc.vfr_hud_encode(speed, speed, heading, throttle, f.geodetic().alt_m, -float(vel[2]))


def _gps_before(f: Any, enc: Any) -> Any:
    vel = f.reported_vel()
    g = f.geodetic()
    fix = mav.GPS_FIX_TYPE_3D_FIX if f.gps_ok else mav.GPS_FIX_TYPE_NO_FIX
    cog = round(math.degrees(math.atan2(vel[1], vel[0])) * 100) % 36000
    eph, epv, h_acc, v_acc, vel_acc = (
        (70, 110, 450, 750, 180) if f.gps_ok else (65535, 65535, 0, 0, 0)
    )
    return enc.gps_raw_int_encode(
        telemetry._time_boot_ms(f) * 1000, fix, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7),
        round(g.alt_m * 1000), eph, epv, round(math.hypot(vel[0], vel[1]) * 100), cog,
        12 if f.gps_ok else 0, 0, h_acc, v_acc, vel_acc, 0, 0,
    )  # fmt: skip


BEFORE = {
    telemetry.GLOBAL_POSITION_INT: _global_before,
    telemetry.LOCAL_POSITION_NED: _local_before,
    telemetry.VFR_HUD: _hud_before,
    telemetry.GPS_RAW_INT: _gps_before,
}


def test_builders_pack_the_bytes_of_the_numpy_values() -> None:
    ap = Autopilot(9, PERSONAS["px4"](), GeoPoint(47.0, 8.0, 400.0), SimAutopilotSettings(), 0.0)
    f, enc = ap.flight, ap.encoder
    rng = np.random.default_rng(3)
    # Halves where rounding ties (x.5 cm, x.005 m/s), zeros, large and small values.
    special = np.array([0.0, -0.0, 0.005, -0.005, 0.015, 1.2345, -7.5e-3, 123.456])
    for k in range(3000):
        f.now = 0.02 * k
        pos = rng.normal(0, 50, 3) if k % 3 else rng.choice(special, 3)
        vel = rng.normal(0, 5, 3) if k % 2 else rng.choice(special, 3)
        f.reported = (np.asarray(pos, dtype=float), np.asarray(vel, dtype=float))
        f.geo, f.geo_at = GeoPoint(47 + pos[0] * 1e-5, 8 + pos[1] * 1e-5, 400 - pos[2]), f.now
        for msg_id, before in BEFORE.items():
            enc.seq = k % 256
            new = telemetry.BUILDERS[msg_id](f, enc).pack(enc)
            enc.seq = k % 256
            assert new == before(f, enc).pack(enc), (k, msg_id, pos, vel)
