"""The offline simulator's engine: messaging model and a vehicle leaving mid-flight."""

from __future__ import annotations

import numpy as np

from swarm_tools.analysis.metrics import snapshot
from swarm_tools.formation_sim.comms import Network, Published
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import run


def _state(n: int, value: float) -> Published:
    return Published(
        np.full((n, 2), value),
        np.zeros((n, 2)),
        np.zeros(n, np.int64),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n, bool),
    )


def test_network_delays_keeps_the_newest_and_loses_at_the_set_rate() -> None:
    net = Network(
        3, dt=0.1, delay=0.2, delay_jitter=0.0, loss=0.0, horizon=1.0, rng=np.random.default_rng(0)
    )
    for step in range(5):
        net.publish(step, np.ones(3, bool), _state(3, float(step)))
        net.receive(step)
        heard, age, fresh = net.view(step, 0.1, stale_after=1.0)
        if step < 2:
            assert not fresh.any()  # 200 ms delay = 2 steps
        else:
            assert fresh[0, 1] and heard.pos[0, 1, 0] == step - 2 and age[0, 1] == 0.2
    lossy = Network(
        2, dt=0.1, delay=0.0, delay_jitter=0.0, loss=0.3, horizon=1.0, rng=np.random.default_rng(1)
    )
    got = 0
    for step in range(2000):
        lossy.publish(step, np.ones(2, bool), _state(2, float(step)))
        lossy.receive(step)
        got += int(lossy.last_rx[0, 1] == step)
    assert abs(got / 2000 - 0.7) < 0.04


def test_the_swarm_respaces_after_a_vehicle_leaves_mid_flight() -> None:
    cfg = FormationSimConfig.model_validate(
        {
            "n": 8,
            "dt": 0.2,
            "max_time": 200,
            "distributed": {"radius": 20, "comm_range": 100, "safety_distance": 2},
            "start": {"size": 20, "offset": [-10, -10], "min_spacing": 3},
            "missions": {
                "line": {
                    "path": {"kind": "line", "start": [0, 0], "end": [200, 0], "spacing": 20},
                    "transit_speed": 1.0,
                }
            },
            "removals": [{"vehicle": 3, "at": 60.0}],
        }
    )
    tr = run(cfg, "line", cfg.missions["line"], seed=4)
    k = len(tr.time) - 1
    assert not tr.alive[k, 3] and tr.alive[k].sum() == 7
    snap = snapshot(tr.pos[k][tr.alive[k]], tr.ref_centre[k], 20.0)
    assert snap.gap_cv < 0.02 and snap.radius_rms_rel < 0.01  # an even ring of 7
    assert tr.s[k][tr.alive[k]].min() > 100  # and it kept going along the path
