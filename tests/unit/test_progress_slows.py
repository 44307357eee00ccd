"""The centre slows when the ring is held back, offline and in the daemon's timing alike.

Until 2026-12-16 a heard speed was carried forward as if its sender could not have braked
since: every vehicle's own braking step lay behind its neighbours' stale speed, every
vehicle adopted that speed again, and the centre never slowed while the ring was unformed
(offline, where messages are one step old, and in the daemon whenever messages are older
than the period). Now a heard vehicle is read at the least it can have moved.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.law import DistributedParams, Egos
from companion.mission import Phase, ProgressInputs, advance_progress, line_path
from companion.mission.vehicle_step import Heard, Memory, Transit, vehicle_step

N = 6
DT = 0.05
SPEED, ACCEL = 2.0, 0.5
LENGTH = 5000.0


def _progress(
    s: np.ndarray, speed: np.ndarray, nbr_s: np.ndarray, nbr_speed: np.ndarray, age: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One progress step for the egos given, every neighbour unformed and in transit."""
    b, k = nbr_s.shape
    _, s2, v2 = advance_progress(
        ProgressInputs(
            phase=np.full(b, int(Phase.TRANSIT)), s=s, speed=speed, formed=np.zeros(b, bool),
            nbr_phase=np.full((b, k), int(Phase.TRANSIT)), nbr_s=nbr_s, nbr_speed=nbr_speed,
            nbr_age=age, nbr_formed=np.zeros((b, k), bool), nbr_valid=np.ones((b, k), bool),
            pred=np.zeros(b, np.int64), succ=np.ones(b, np.int64) % k,
        ),
        SPEED, ACCEL, DT, LENGTH,
    )  # fmt: skip
    return s2, v2


def test_offline_lock_step_an_unformed_ring_brakes_to_a_stop() -> None:
    # The offline engine: every vehicle publishes before it updates (s_lead = 0), so what
    # it hears is one step old and is carried over age + dt − s_lead = dt.
    s, speed = np.zeros(N), np.full(N, SPEED)
    others = np.array([[j for j in range(N) if j != i] for i in range(N)])
    speeds = []
    for _ in range(round(6.0 / DT)):
        s, speed = _progress(s, speed, s[others], speed[others], np.full((N, N - 1), DT))
        speeds.append(speed.max())
    assert speeds[round(1.0 / DT)] == pytest.approx(SPEED - ACCEL * 1.0, abs=ACCEL * DT)
    assert speeds[-1] == 0.0  # stopped within SPEED / ACCEL = 4 s


@pytest.mark.parametrize("delay", [0.0, 0.2])
def test_daemon_timing_an_unformed_ring_brakes_to_a_stop(delay: float) -> None:
    # The daemon: vehicles tick out of phase and publish right after they update
    # (s_lead = dt); a message arrives ``delay`` after it was sent.
    sub = 10
    h = DT / sub
    s, speed = np.zeros(N), np.full(N, SPEED)
    sent: list[tuple[float, int, float, float]] = []  # time, id, s, speed
    for step in range(round(8.0 / h)):
        t = step * h
        for i in range(N):
            if (step - i) % sub:
                continue
            heard = {}
            for when, j, sj, vj in sent:
                if j != i and when + delay <= t + 1e-12:
                    heard[j] = (when, sj, vj)
            if heard:
                ids = sorted(heard)
                age = np.array([[t - heard[j][0] for j in ids]])
                nbr_s = np.array([[heard[j][1] for j in ids]])
                nbr_v = np.array([[heard[j][2] for j in ids]])
                s2, v2 = _progress(s[i : i + 1], speed[i : i + 1], nbr_s, nbr_v, age)
                s[i], speed[i] = s2[0], v2[0]
            else:
                s[i] += speed[i] * DT
            sent.append((t, i, float(s[i]), float(speed[i])))
        sent = [m for m in sent if m[0] > t - delay - 2 * DT]
    assert speed.max() == 0.0  # stopped within SPEED / ACCEL = 4 s (+ the delay)


def test_the_centre_waits_for_a_blocked_vehicle_and_moves_on_after() -> None:
    """Lock step through the whole vehicle step (law, formed test, progress): one vehicle of
    a formed ring in transit is held where it is for 15 s."""
    radius = 15.0
    params = DistributedParams(
        radius=radius, comm_range=200.0, v_max=5.0, a_max=3.0, safety_distance=3.0
    )
    transit = Transit(line_path((0.0, 0.0), (LENGTH, 0.0), 10.0), SPEED, ACCEL)
    ang = 2 * math.pi * np.arange(N) / N
    pos = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    cmd = np.zeros((N, 2))
    memory = Memory.initial(N)
    ids = np.arange(N)
    others = np.array([[j for j in range(N) if j != i] for i in range(N)])
    speed_at: dict[int, float] = {}
    for k in range(round(40.0 / DT)):
        heard = Heard(
            pos=pos[others], vel=cmd[others], ids=others, valid=np.ones((N, N - 1), bool),
            age=np.zeros((N, N - 1)), phase=memory.phase[others], s=memory.s[others],
            speed=memory.speed[others], formed=memory.law.formed[others],
            slot=None if memory.slot is None else memory.slot[others],
        )  # fmt: skip
        step = vehicle_step(
            Egos(pos, cmd, ids), heard, np.full(N, N), memory, transit, params, DT,
            s_lead=0.0, extrapolate=True,
        )  # fmt: skip
        cmd, memory = step.velocity, step.memory
        vel = cmd.copy()
        if 10.0 <= k * DT < 25.0:
            vel[0] = 0.0  # blocked
        pos = pos + vel * DT
        speed_at[k] = float(memory.speed.max())
    assert speed_at[round(9.0 / DT)] == pytest.approx(SPEED)  # in transit before
    assert max(speed_at[k] for k in range(round(17.0 / DT), round(25.0 / DT))) == 0.0
    assert speed_at[round(39.0 / DT)] == pytest.approx(SPEED)  # and after
