"""Per-step values made cheaper keep their numbers: the gyro noise drawn in blocks is the
generator's stream of one draw of three a step, and the step's report as floats is the
report's arrays converted, made again when the report changes."""

from __future__ import annotations

import numpy as np

from sim_bridge.autopilot import Autopilot, SimAutopilotSettings
from sim_bridge.flight import GYRO_NOISE, IMU_BLOCK
from sim_bridge.personas import PERSONAS
from swarm_common.geodesy import GeoPoint

DT = 0.02


def _autopilot(seed: int = 4) -> Autopilot:
    settings = SimAutopilotSettings(ready_after=0.0, seed=seed)
    return Autopilot(6, PERSONAS["px4"](), GeoPoint(47.0, 8.0, 400.0), settings, 0.0)


def test_gyro_noise_in_blocks_is_one_draw_of_three_a_step() -> None:
    ap = _autopilot()
    f = ap.flight
    ref = np.random.default_rng((f.settings.seed + f.sysid) * 7919 + 17)
    f.arm(True, "test")  # attitude changes too: the rates are the change plus the noise
    steps = 3 * IMU_BLOCK + 5  # across block edges
    for k in range(1, steps + 1):
        roll, pitch = f.state.roll, f.state.pitch
        ap.advance(k * DT, DT)
        noise = ref.normal(0.0, GYRO_NOISE, 3)
        want = (
            (f.state.roll - roll) / DT + noise[0],
            (f.state.pitch - pitch) / DT + noise[1],
            f.state.yaw_rate + noise[2],
        )
        assert f.body_rates == want, k
        assert all(type(r) is float for r in f.body_rates)


def test_reported_floats_follow_the_report() -> None:
    ap = _autopilot()
    f = ap.flight
    f.settings.limits = type(f.settings.limits)(noise_pos=0.3, noise_vel=0.1)
    ap.advance(DT, DT)
    pos, vel = f.reported_floats()
    assert pos == f.reported_pos().tolist() and vel == f.reported_vel().tolist()
    assert f.reported_floats()[0] is pos  # converted once a step
    ap.advance(2 * DT, DT)  # a new step: a new noisy sample
    pos2, _ = f.reported_floats()
    assert pos2 is not pos and pos2 == f.reported_pos().tolist()
    f.reported = (np.array([1.0, -2.0, -3.0]), np.array([0.5, 0.0, -0.0]))  # set from outside
    assert f.reported_floats() == ([1.0, -2.0, -3.0], [0.5, 0.0, -0.0])
