"""Paper mode side by side (issue 15 §4): the appendix's exact start, its own convergence
time per run, and runs long enough for that test to pass."""

from __future__ import annotations

import math

import numpy as np

from companion.law.params import PaperParams
from companion.mission.spec import MissionSpec
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.engine import run
from swarm_tools.formation_sim.evaluate import evaluate, step_series


def _cfg(**kw: object) -> FormationSimConfig:
    base: dict[str, object] = dict(
        mode="paper", n=6, dt=1.0, max_time=100.0,
        paper=PaperParams(radius=20.0, comm_range=100.0, v_max=5.0),
        start={"size": 20.0, "offset": (0.0, 0.0), "rounded": True},
        missions={"line": MissionSpec(path={"kind": "line", "start": (0.0, 0.0),
                                            "end": (30.0, 0.0), "spacing": 10.0})},
    )  # fmt: skip
    base.update(kw)
    return FormationSimConfig.model_validate(base)


def test_the_exact_start_is_whole_metres_in_the_box_with_no_spacing() -> None:
    cfg = _cfg(n=200)  # 200 vehicles in a 20 m box: only possible without a minimum spacing
    tr = run(cfg.model_copy(update={"paper_min_steps": 1, "max_time": 1.0}), "line",
             cfg.missions["line"], 3)  # fmt: skip
    start = tr.pos[0]
    assert np.array_equal(start, np.round(start)) and start.min() >= 0 and start.max() <= 20
    assert len({tuple(p) for p in start}) < 200  # ties happen, as with the appendix's round()


def test_paper_mode_runs_at_least_paper_min_steps_and_records_its_own_convergence() -> None:
    cfg = _cfg()
    tr = run(cfg, "line", cfg.missions["line"], 0)
    # max_time is 100 steps, but the default floor is 20,000 (or until the path ends).
    assert len(tr.time) > 100
    m = evaluate(tr, cfg.thresholds, 1.0, step_series(tr))
    conv = m["appendix_converged_s"]
    assert m["appendix_converged"] == (tr.appendix_converged_s is not None)
    if m["appendix_converged"]:
        assert 0 <= conv < tr.time[-1] + 1
        # The first path point is left exactly when the test first passes.
        k = round(conv / cfg.dt)
        assert (tr.ref_centre[: k + 1] == tr.path.waypoints[0]).all()
        assert not (tr.ref_centre[k + 2 :] == tr.path.waypoints[0]).all(axis=1).any()
    else:
        assert math.isnan(conv) and len(tr.time) >= 20_000
    short = run(cfg.model_copy(update={"paper_min_steps": 0}), "line", cfg.missions["line"], 0)
    assert len(short.time) <= 100
