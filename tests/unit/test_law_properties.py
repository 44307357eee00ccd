"""Property tests: no finite input makes either law produce NaN, infinity or speed > Vmax."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from companion.law import DistributedParams, LawState, PaperParams, distributed_step, paper_step
from tests.unit.swarm_views import swarm_views

coord = st.floats(-5000.0, 5000.0, allow_nan=False, allow_infinity=False, width=64)
speed = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False, width=64)


@st.composite
def swarms(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = draw(st.integers(1, 9))
    pos = draw(arrays(np.float64, (n, 2), elements=coord))
    # Force the hard cases in: coincident vehicles and a vehicle exactly at the centre.
    if n >= 2 and draw(st.booleans()):
        pos[1] = pos[0]
    if draw(st.booleans()):
        pos[0] = 0.0
    vel = draw(arrays(np.float64, (n, 2), elements=speed))
    heard = draw(arrays(np.bool_, (n, n)))
    return pos, vel, heard


@settings(max_examples=300, deadline=None)
@given(
    swarms(),
    st.sampled_from([None, 2.0]),
    st.floats(0.01, 1.0),
    st.booleans(),
    st.tuples(speed, speed),
)
def test_distributed_output_is_finite_and_within_vmax(swarm, a_max, dt, formed, centre_vel) -> None:
    pos, vel, heard = swarm
    params = DistributedParams(
        radius=50.0, comm_range=300.0, v_max=5.0, a_max=a_max, safety_distance=3.0
    )
    egos, nbrs, target, state = swarm_views(pos, vel, centre_vel=centre_vel, heard=heard)
    if formed:
        state = LawState(state.alpha, state.beta, np.ones(len(pos), bool), state.noise)
    out = distributed_step(egos, nbrs, target, state, params, dt)
    assert np.isfinite(out.velocity).all()
    assert (np.hypot(out.velocity[:, 0], out.velocity[:, 1]) <= params.v_max * (1 + 1e-9)).all()
    assert np.isfinite(out.slot).all()


@settings(max_examples=300, deadline=None)
@given(swarms(), st.tuples(coord, coord))
def test_paper_output_is_finite_and_within_vmax(swarm, centre) -> None:
    pos, _vel, _heard = swarm
    if len(pos) < 2:
        pos = np.vstack([pos, pos + 1.0])
    step = paper_step(pos, np.asarray(centre), PaperParams())
    assert np.isfinite(step.velocity).all()
    assert (np.hypot(step.velocity[:, 0], step.velocity[:, 1]) <= 5.0 * (1 + 1e-9)).all()
