"""``publish_every`` in the offline simulator: the companion's rule (every N-th update, at
once on a surprise, a new phase, waypoint or formed flag, or entering a neighbour's
influence distance), and at the default 1 the very runs of before."""

from __future__ import annotations

import hashlib
import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from companion.autopilot.interface import Telemetry
from companion.publisher import Progress, StatePublisher
from companion.safety import OwnState
from companion.urgency import entering
from swarm_common.config import load_model
from swarm_tools.formation_sim.comms import Network, Published
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import run
from swarm_tools.formation_sim.publishing import Sender

ROOT = Path(__file__).parents[2]
M_PER_DEG = 111_319.49
INFLUENCE = 7.5
DT = 0.05

# (case, overrides of config/formation_paper.yaml) and each seed's trajectory digest at
# cbfabfe (main before publish_every was modelled offline).
CASES: dict[str, dict[str, Any]] = {
    "broadcast": {"n": 12, "max_time": 120.0},
    "lossy": {
        "n": 12, "dt": 0.1, "max_time": 20.0,
        "comms": {"update_rate": 10.0, "delay": 0.2, "loss": 0.2, "stale_after": 1.0},
    },
    "jitter": {
        "n": 8, "dt": 0.05, "max_time": 10.0,
        "comms": {"update_rate": 20.0, "update_jitter": 0.1, "delay_jitter": 0.05},
    },
}  # fmt: skip
MAIN_DIGESTS = {
    ("broadcast", 0): "21db5bf31d85ac14",
    ("broadcast", 7): "23212c5fec6c526d",
    ("lossy", 0): "18c3d6e4caff1c28",
    ("lossy", 7): "75b076466038e264",
    ("jitter", 0): "c5c36e0456757679",
    ("jitter", 7): "2c5ec7a72187d3ff",
}


def trajectory_digest(
    case: str, seed: int, publish_every: int | None = None, repeat: bool | None = None
) -> str:
    """sha256 (16 hex digits) of one run's positions, velocities, phases and progress."""
    base = load_model(ROOT / "config" / "formation_paper.yaml", FormationSimConfig).model_dump()
    over = CASES[case]
    if publish_every is not None:
        over = {**over, "comms": {**over.get("comms", {}), "publish_every": publish_every}}
    if repeat is not None:
        over = {**over, "comms": {**over.get("comms", {}), "publish_repeat": repeat}}
    cfg = FormationSimConfig.model_validate({**base, **over})
    tr = run(cfg, "line", cfg.missions["line"], seed)
    h = hashlib.sha256()
    for a in (tr.pos, tr.vel, tr.phase, tr.s):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize(("case", "seed"), sorted(MAIN_DIGESTS))
def test_publish_every_1_gives_mains_runs_bit_for_bit(case: str, seed: int) -> None:
    assert trajectory_digest(case, seed) == MAIN_DIGESTS[case, seed]
    assert trajectory_digest(case, seed, publish_every=1) == MAIN_DIGESTS[case, seed]
    assert trajectory_digest(case, seed, 1, repeat=False) == MAIN_DIGESTS[case, seed]


def test_repeat_changes_nothing_at_publish_every_1_and_changes_the_run_above() -> None:
    """At 1 every update is sent anyway; at 2 the repeats are states sent that were not."""
    assert trajectory_digest("lossy", 0, 1, repeat=True) == MAIN_DIGESTS["lossy", 0]
    assert trajectory_digest("lossy", 0, 2, repeat=True) != trajectory_digest("lossy", 0, 2)


def test_publish_every_above_1_sends_fewer_states_and_changes_the_run() -> None:
    assert trajectory_digest("lossy", 0, publish_every=2) != MAIN_DIGESTS["lossy", 0]


# One vehicle's scripted ticks: (pos north/east, vel, phase, waypoint, formed, neighbour pos).
Tick = tuple[tuple[float, float], tuple[float, float], int, int, bool, tuple[float, float]]


def _script() -> list[Tick]:
    """Cruise, a sharp turn, new phase, waypoint and flag, a neighbour entering the influence
    distance twice, and a jump in position; each event a few ticks apart."""
    ticks: list[Tick] = []
    pos, vel = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    for k in range(48):
        if k == 10:
            vel = np.array([2.0, 1.0])  # a turn: 1 m/s off the sent velocity
        if k == 44:
            pos = pos + np.array([0.0, 1.0])  # a jump: 1 m off the prediction
        phase = 1 if k < 17 else 2
        waypoint = 0 if k < 21 else 1
        formed = k >= 25
        near = 5.0 if 29 <= k < 33 or k >= 37 else 30.0  # enters at 29 and at 37
        ticks.append(((pos[0], pos[1]), (vel[0], vel[1]), phase, waypoint, formed,
                      (pos[0] + near, pos[1])))  # fmt: skip
        pos = pos + vel * DT
    return ticks


def _companion_sends(ticks: list[Tick], every: int, repeat: bool = False) -> list[int]:
    """The ticks on which the companion's publisher sends, as the daemon's ``_publish``."""
    pub, near_before, sent = StatePublisher(0, boot=1), frozenset[int](), []
    for k, ((n, e), (vn, ve), phase, waypoint, formed, (bn, be)) in enumerate(ticks):
        t = k * DT
        tel = Telemetry(received=t, lat=n / M_PER_DEG, lon=e / M_PER_DEG, alt=0.0,
                        vel=(vn, ve, 0.0))  # fmt: skip
        own = OwnState(np.array([n, e, 0.0]), np.array([vn, ve, 0.0]), t)
        msg = pub.message(own, tel, Progress(0.0, 0.0, waypoint, phase, formed, True), t)
        near, entered = entering(msg.pos, [(1, (bn, be, 0.0))], near_before, INFLUENCE, 1.0)
        if pub.due(msg, msg.surprise or entered, every, repeat):
            pub.sent(tel, t, msg)
            near_before = near
            sent.append(k)
    return sent


def _offline_sends(ticks: list[Tick], every: int, repeat: bool = False) -> list[int]:
    """The ticks on which the simulator's :class:`Sender` sends vehicle 0's state."""
    sender, sent = Sender(2, every, INFLUENCE, repeat), []
    update = np.array([True, False])
    have = np.array([[False, True], [False, False]])
    for k, (p, v, phase, waypoint, formed, other) in enumerate(ticks):
        heard = np.zeros((2, 2, 2))
        heard[0, 1] = other
        send = sender.due(
            k * DT, update, np.array([p, other]), np.array([v, (0.0, 0.0)]),
            np.array([phase, 0]), np.array([waypoint, 0]), np.array([formed, False]), heard,
            have,
        )  # fmt: skip
        if send[0]:
            sent.append(k)
    assert sender.count == len(sent)
    return sent


def test_the_offline_rule_agrees_with_the_companions_publisher_on_a_scripted_flight() -> None:
    ticks = _script()
    for every in (1, 2, 4):
        assert _offline_sends(ticks, every) == _companion_sends(ticks, every), every
    # every 4th, and at once: the turn (10), phase (17), waypoint (21), formed (25), the
    # neighbour entering (29, 37; not at leaving, 33) and the jump (44)
    assert _offline_sends(ticks, 4) == [0, 4, 8, 10, 14, 17, 21, 25, 29, 33, 37, 41, 44]


def test_with_repeat_each_urgent_or_changed_state_goes_out_once_more_on_the_next_tick() -> None:
    ticks = _script()
    for every in (1, 2, 4):
        assert _offline_sends(ticks, every, True) == _companion_sends(ticks, every, True), every
    # the first (0), the turn (10), phase (17), waypoint (21), formed (25), the neighbour
    # entering (29, 37) and the jump (44), each also on the next tick; every 4th counted
    # from the repeat; the repeat itself not repeated
    assert _offline_sends(ticks, 4, True) == [
        0, 1, 5, 9, 10, 11, 15, 17, 18, 21, 22, 25, 26, 29, 30, 34, 37, 38, 42, 44, 45,
    ]  # fmt: skip


def _cruise(sender: Sender, updates: int, turn_from: int | None = None) -> list[int]:
    """``updates`` of 25 vehicles in a straight-line cruise at 2 m/s, far apart (a 90° turn
    over 0.5 s from ``turn_from``); the updates on which vehicle 0 sends."""
    n = 25
    pos = np.stack([np.arange(n) * 50.0, np.zeros(n)], axis=1)
    heading, sent = 0.0, []
    for k in range(updates):
        if turn_from is not None and turn_from <= k < turn_from + 10:
            heading += math.pi / 20
        vel = np.tile([2.0 * math.cos(heading), 2.0 * math.sin(heading)], (n, 1))
        heard = np.broadcast_to(pos, (n, n, 2))
        zeros = np.zeros(n, dtype=np.int64)
        send = sender.due(k * DT, np.ones(n, dtype=bool), pos, vel, zeros, zeros,
                          np.zeros(n, dtype=bool), heard, np.ones((n, n), dtype=bool))  # fmt: skip
        if send[0]:
            sent.append(k)
        pos = pos + vel * DT
    return sent


def test_at_4_a_straight_line_cruise_sends_a_quarter_of_the_states() -> None:
    sender = Sender(25, 4, INFLUENCE)
    assert _cruise(sender, 400) == list(range(0, 400, 4))
    assert sender.count == 25 * 100


def test_a_sharp_turn_is_sent_at_once_as_a_surprise() -> None:
    straight = _cruise(Sender(25, 4, INFLUENCE), 40)
    turning = _cruise(Sender(25, 4, INFLUENCE), 40, turn_from=20)
    assert [k for k in straight if 20 <= k < 30] == [20, 24, 28]
    during = [k for k in turning if 20 <= k < 30]
    assert len(during) >= 5  # dv ≥ 0.5 m/s every second update, not every fourth
    assert all(b - a <= 2 for a, b in itertools.pairwise(during))


def test_states_too_far_apart_for_stale_after_are_a_config_error() -> None:
    FormationSimConfig(dt=0.1, comms={"update_rate": 10.0, "publish_every": 3, "stale_after": 1.0})
    with pytest.raises(ValidationError, match="publish_every 4"):
        FormationSimConfig(
            dt=0.1, comms={"update_rate": 10.0, "publish_every": 4, "stale_after": 1.0}
        )
    with pytest.raises(ValidationError, match="publish_every 2"):
        FormationSimConfig(dt=1.0, comms={"publish_every": 2})  # an update per 1 s step


def _state(n: int, x: float) -> Published:
    z = np.zeros(n)
    return Published(
        pos=np.full((n, 2), x), vel=np.zeros((n, 2)), phase=np.zeros(n, dtype=np.int64), s=z,
        speed=z, formed=np.zeros(n, dtype=bool),
    )  # fmt: skip


def test_a_position_older_than_the_history_is_not_taken_for_one_heard() -> None:
    """A sender heard once and then silent: its old position is what the receiver holds,
    until the history's slot is written again, when it is taken as none (not a later state
    the receiver never heard)."""
    net = Network(2, 0.1, 0.0, 0.0, 0.0, 1.0, np.random.default_rng(0))
    net.publish(0, np.array([True, True]), _state(2, 1.0))
    net.receive(0)
    for step in range(1, net.size + 2):  # both fall silent: states recorded, none sent
        net.publish(step, np.array([False, False]), _state(2, 100.0 + step))
        net.receive(step)
        pos, have = net.heard_pos(step)
        if step < net.size:
            assert have[0, 1] and pos[0, 1, 0] == 1.0, step
        else:
            assert not have[0, 1], step
