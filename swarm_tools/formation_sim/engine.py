"""Run one seeded start of one mission, in either law mode, in simulated time.

The vehicles are point masses tracking their commanded velocity (optionally with an
acceleration limit). In ``distributed`` mode every vehicle runs the daemon's step
(:func:`companion.mission.vehicle_step.vehicle_step`: law, then progress) on the messages it
has received (see :mod:`swarm_tools.formation_sim.comms`), over the neighbour slots a
spatial index gives it (:mod:`swarm_tools.formation_sim.neighbourhood`) when every receiver
holds the same messages, else over every sender; in ``paper`` mode
the swarm runs the appendix algorithm, which needs the global state by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from companion.law import Egos
from companion.law.paper import paper_converged, paper_step
from companion.law.speed import limit_acceleration_rows
from companion.mission.avoidance import ObstaclePlan, obstacle_plan
from companion.mission.leader import HeardLead, LeadMemory
from companion.mission.path import Path
from companion.mission.progress import Phase
from companion.mission.spec import MissionSpec
from companion.mission.vehicle_step import Heard, Memory, Transit, vehicle_step
from swarm_tools.formation_sim.comms import Network, Published
from swarm_tools.formation_sim.config import FormationSimConfig
from swarm_tools.formation_sim.neighbourhood import local_heard
from swarm_tools.formation_sim.publishing import Sender
from swarm_tools.formation_sim.sensing import SimSensing

FloatArray = NDArray[np.float64]


@dataclass
class Trajectory:
    """Everything recorded of one run, one row per simulation step."""

    mode: str
    mission: str
    seed: int
    dt: float
    radius: float
    v_max: float
    safety_distance: float
    comm_range: float
    path: Path
    time: FloatArray  # (T,)
    pos: FloatArray  # (T, N, 2)
    vel: FloatArray  # (T, N, 2)
    alive: NDArray[np.bool_]  # (T, N)
    phase: NDArray[np.int64]  # (T, N)
    s: FloatArray  # (T, N) arc length of each vehicle's centre
    ref_centre: FloatArray  # (T, 2) the swarm's reference centre on the path
    guard_steps: int  # vehicle-ticks on which the separation guard acted
    states_sent: int = 0  # states the vehicles sent (distributed mode: publish_every)
    obstacles: ObstaclePlan | None = None  # the mission's map and ring radius plan
    leader: NDArray[np.int64] | None = None  # (T, N) whom each takes for the leader
    hop: NDArray[np.int64] | None = None  # (T, N) hop index from it (leader mode)
    # Paper mode: when the appendix's own test first passed at the first path point (None:
    # never, or not paper mode).
    appendix_converged_s: float | None = None
    # Sensed obstacles: when each vehicle first knew each (N, O), inf never (None: no sensing).
    sensed_seen: FloatArray | None = None


def random_start(
    rng: np.random.Generator, n: int, size: float, corner: FloatArray, min_spacing: float
) -> FloatArray:
    """``n`` points uniform in the square [corner, corner + size]², at least ``min_spacing``
    apart (sequential rejection sampling; raises if the box cannot hold them)."""
    pts = np.empty((n, 2))
    count = 0
    for _ in range(200 * n + 1000):
        p = corner + rng.random(2) * size
        if count == 0 or np.hypot(*(pts[:count] - p).T).min() >= min_spacing:
            pts[count] = p
            count += 1
            if count == n:
                return pts
    raise ValueError(f"cannot place {n} vehicles {min_spacing} m apart in a {size} m box")


def _start(cfg: FormationSimConfig, path: Path, rng: np.random.Generator) -> FloatArray:
    corner = path.waypoints[0] + np.asarray(cfg.start.offset)
    if cfg.start.rounded:  # the appendix's C = round(rand(N,2)*100): ties are possible
        return np.asarray(corner + np.round(rng.random((cfg.n, 2)) * cfg.start.size))
    spacing = cfg.start.min_spacing
    if spacing is None:
        spacing = cfg.distributed.safety_distance
    return random_start(rng, cfg.n, cfg.start.size, corner, spacing)


def run(
    cfg: FormationSimConfig, name: str, mission: MissionSpec, seed: int, *, all_pairs: bool = False
) -> Trajectory:
    """One run of the configured mode (``all_pairs``: every sender in every ego's view, never
    the spatial index: the reference it must equal)."""
    if cfg.mode == "paper":
        return _run_paper(cfg, name, mission, seed)
    return _run_distributed(cfg, name, mission, seed, all_pairs)


class _Recorder:
    def __init__(self, steps: int, n: int) -> None:
        self.pos = np.zeros((steps, n, 2))
        self.vel = np.zeros((steps, n, 2))
        self.alive = np.zeros((steps, n), dtype=bool)
        self.phase = np.zeros((steps, n), dtype=np.int64)
        self.s = np.zeros((steps, n))
        self.centre = np.zeros((steps, 2))
        self.leader = np.full((steps, n), -1, dtype=np.int64)
        self.hop = np.full((steps, n), -1, dtype=np.int64)
        self.count = 0

    def add(
        self,
        pos: FloatArray,
        vel: FloatArray,
        alive: NDArray[np.bool_],
        phase: NDArray[np.int64],
        s: FloatArray,
        centre: FloatArray,
        lead: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None,
    ) -> None:
        k = self.count
        if lead is not None:
            self.leader[k], self.hop[k] = lead
        self.pos[k], self.vel[k], self.alive[k] = pos, vel, alive
        self.phase[k], self.s[k], self.centre[k] = phase, s, centre
        self.count += 1

    def trajectory(
        self,
        cfg: FormationSimConfig,
        name: str,
        seed: int,
        path: Path,
        guard_steps: int,
        obstacles: ObstaclePlan | None = None,
    ) -> Trajectory:
        k = self.count
        law = cfg.law()
        return Trajectory(
            mode=cfg.mode,
            mission=name,
            seed=seed,
            dt=cfg.dt,
            radius=law.radius,
            v_max=law.v_max,
            safety_distance=cfg.distributed.safety_distance,
            comm_range=law.comm_range,
            path=path,
            time=np.arange(k, dtype=np.float64) * cfg.dt,
            pos=self.pos[:k],
            vel=self.vel[:k],
            alive=self.alive[:k],
            phase=self.phase[:k],
            s=self.s[:k],
            ref_centre=self.centre[:k],
            guard_steps=guard_steps,
            obstacles=obstacles,
            leader=self.leader[:k],
            hop=self.hop[:k],
        )


def _shape_ok(pos: FloatArray, centre: FloatArray, radius: float, cfg: FormationSimConfig) -> bool:
    rel = pos - centre
    phi = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
    gaps = np.diff(np.concatenate([phi, [phi[0] + 2 * np.pi]]))
    cv = gaps.std() / (2 * np.pi / len(pos))
    rms = np.sqrt(np.mean((np.hypot(rel[:, 0], rel[:, 1]) - radius) ** 2)) / radius
    th = cfg.thresholds
    return bool(cv <= th.formed_gap_cv and rms <= th.formed_radius_rms)


def _dense_heard(
    net: Network, k: int, dt: float, stale_after: float, idx: NDArray[np.int64]
) -> tuple[Heard, NDArray[np.int64]]:
    heard, age, fresh = net.view(k, dt, stale_after)
    valid = fresh[idx]
    n = fresh.shape[0]
    return Heard(
        pos=heard.pos[idx],
        vel=heard.vel[idx],
        ids=np.broadcast_to(np.arange(n, dtype=np.int64), (idx.size, n)),
        valid=valid,
        age=np.where(valid, age[idx], 0.0),
        phase=heard.phase[idx],
        s=heard.s[idx],
        speed=heard.speed[idx],
        formed=heard.formed[idx],
        lead=_heard_lead(heard, idx),
        slot=None if heard.slot is None else heard.slot[idx],
    ), valid.sum(axis=1) + 1


def _run_distributed(
    cfg: FormationSimConfig, name: str, mission: MissionSpec, seed: int, all_pairs: bool
) -> Trajectory:
    law = cfg.distributed
    path = mission.path.build()
    rng = np.random.default_rng(seed)
    n, dt = cfg.n, cfg.dt
    pos = _start(cfg, path, rng)
    vel = np.zeros((n, 2))
    cmd = np.zeros((n, 2))
    ids = np.arange(n, dtype=np.int64)
    reach = law.comm_range * (1.0 + law.range_tolerance)
    rule = mission.leader_rule()
    memory = Memory.initial(n, None if rule is None else LeadMemory.initial(ids, rule))
    plan = obstacle_plan(path, mission.map_obstacles(), mission.avoidance, law.radius)
    transit = Transit(path, mission.transit_speed, mission.transit_accel, plan)
    sensing = None
    if mission.sensing is not None:
        sensing = SimSensing.of(mission, path, n, reach, law.radius)
        plan = obstacle_plan(path, mission.obstacles, mission.avoidance, law.radius)  # metrics
    alive = np.ones(n, dtype=bool)
    removal_at = np.full(n, np.inf)
    for r in cfg.removals:
        removal_at[r.vehicle] = min(removal_at[r.vehicle], r.at)

    comms = cfg.comms
    period = 1.0 / comms.update_rate if comms.update_rate else dt
    control_dt = max(period, dt)
    next_update = rng.uniform(0.0, period, n) if comms.update_rate else np.zeros(n)
    net = Network(n, dt, comms.delay, comms.delay_jitter, comms.loss, comms.stale_after, rng)
    influence = law.safety_distance * law.repulsion_influence
    sender = Sender(n, cfg.publish_every_n, influence, comms.publish_repeat)

    steps = round(cfg.max_time / dt)
    rec = _Recorder(steps, n)
    dwell_steps = max(1, round(cfg.thresholds.dwell / dt))
    held = 0
    guard_steps = 0
    done_at: int | None = None
    for k in range(steps):
        t = k * dt
        alive &= removal_at > t + 1e-9
        live_s = memory.s[alive] if alive.any() else memory.s
        ref_centre = path.point(np.asarray(np.median(live_s)))
        lead = None if memory.lead is None else (memory.lead.leader, memory.lead.hop)
        rec.add(pos, vel, alive, memory.phase, memory.s, ref_centre, lead)
        if cfg.form_only and alive.sum() >= 2:
            held = held + 1 if _shape_ok(pos[alive], ref_centre, law.radius, cfg) else 0
            if held >= dwell_steps:
                break
        if done_at is not None and k >= done_at:
            break

        due = alive & (t + 1e-9 >= next_update)
        # Each tick: publish own state, hear what has arrived, then decide.
        net.publish(k, _sends(sender, net, k, t, due, pos, vel, memory, path), _published(
            pos, vel, memory, sensing))  # fmt: skip
        net.receive(k)
        groups: list[tuple[NDArray[np.int64], Transit]] = []
        if due.any():
            groups = [(np.flatnonzero(due), transit)]
        if sensing is not None and groups:  # each ego plans on the obstacles it knows
            sensing.update(t, groups[0][0], pos, net, k, dt, comms.stale_after)
            groups = [(g, replace(transit, obstacles=p)) for g, p in sensing.groups(groups[0][0])]
        for idx, known in groups:
            if net.broadcast and not all_pairs and rule is None:  # leader mode: all pairs
                state, age, fresh = net.sender_view(k, dt, comms.stale_after)
                heard, n_live = local_heard(
                    state, age, fresh, pos[idx], idx, reach, control_dt, comms.extrapolate
                )
            else:
                heard, n_live = _dense_heard(net, k, dt, comms.stale_after, idx)
            step = vehicle_step(
                Egos(pos[idx], cmd[idx], ids[idx]),  # the slew limit starts from the last command
                heard,
                n_live,
                memory.select(idx),
                known,
                law,
                control_dt,
                # Published before the sender updates: its s stands for its state instant.
                s_lead=0.0,
                extrapolate=comms.extrapolate,
                rule=rule,
            )
            cmd[idx] = step.velocity
            guard_steps += int(step.law.guard_active.sum())
            memory = memory.put(idx, step.memory)
            jitter = rng.uniform(-comms.update_jitter, comms.update_jitter, idx.size)
            next_update[idx] += period * (1.0 + jitter)
            if done_at is None and (memory.phase[alive] == Phase.ARRIVED).all():
                done_at = k + dwell_steps

        want = cmd if cfg.vehicle_tau <= 0 else vel + (cmd - vel) * min(1.0, dt / cfg.vehicle_tau)
        vel = np.where(
            alive[:, None], limit_acceleration_rows(want, vel, _limit(cfg.vehicle_a_max), dt), 0.0
        )
        pos = pos + vel * dt
    tr = rec.trajectory(cfg, name, seed, path, guard_steps, plan)
    tr.sensed_seen = None if sensing is None else sensing.seen
    tr.states_sent = sender.count
    return tr


def _sends(
    sender: Sender, net: Network, step: int, t: float, due: NDArray[np.bool_], pos: FloatArray,
    vel: FloatArray, memory: Memory, path: Path,
) -> NDArray[np.bool_]:  # fmt: skip
    """Which of the vehicles updating now (``due``) send the state they publish."""
    heard, have = net.heard_pos(step) if sender.every > 1 else (None, None)
    waypoint = path.waypoint_index(memory.s)
    return sender.due(t, due, pos, vel, memory.phase, waypoint, memory.law.formed, heard, have)


def _published(
    pos: FloatArray, vel: FloatArray, memory: Memory, sensing: SimSensing | None = None
) -> Published:
    """What every vehicle publishes this step (copies: the memory moves on)."""
    lead = memory.lead
    state = Published(
        pos.copy(), vel.copy(), memory.phase.copy(), memory.s.copy(), memory.speed.copy(),
        memory.law.formed.copy(),
        *(() if lead is None else (
            lead.leader.copy(), lead.age.copy(), lead.hop.copy(), lead.centre.copy(),
            lead.centre_vel.copy(), lead.known.copy(),
        )),
    )  # fmt: skip
    if memory.slot is not None:
        state.slot = memory.slot.copy()
    if sensing is not None:
        state.sensed = sensing.seen.copy()
    return state


def _heard_lead(heard: Published, idx: NDArray[np.int64]) -> HeardLead | None:
    """The leader views heard by the egos ``idx`` (None in path mode)."""
    if heard.leader is None:
        return None
    assert heard.lead_age is not None and heard.hop is not None and heard.known is not None
    assert heard.centre is not None and heard.centre_vel is not None
    return HeardLead(
        heard.leader[idx], heard.lead_age[idx], heard.hop[idx], heard.centre[idx],
        heard.centre_vel[idx], heard.known[idx],
    )  # fmt: skip


def _limit(a_max: float | None) -> float:
    return math.inf if a_max is None else a_max


def _run_paper(cfg: FormationSimConfig, name: str, mission: MissionSpec, seed: int) -> Trajectory:
    params = cfg.paper
    path = mission.path.build()
    rng = np.random.default_rng(seed)
    n, dt = cfg.n, cfg.dt
    pos = _start(cfg, path, rng)
    vel = np.zeros((n, 2))
    alive = np.ones(n, dtype=bool)
    points = path.waypoints
    kk = 0
    steps = max(round(cfg.max_time / dt), cfg.paper_min_steps)
    rec = _Recorder(steps, n)
    converged_at: float | None = None
    dwell_steps = max(1, round(cfg.thresholds.dwell / dt))
    held = 0
    for _ in range(steps):
        phase_now = Phase.FORM if kk == 0 else Phase.TRANSIT
        if kk >= len(points):
            phase_now = Phase.ARRIVED
        centre = points[min(kk, len(points) - 1)]
        rec.add(
            pos,
            vel,
            alive,
            np.full(n, phase_now, dtype=np.int64),
            np.full(n, path.cumulative[min(kk, len(points) - 1)]),
            centre,
        )
        if cfg.form_only:
            held = held + 1 if _shape_ok(pos, centre, params.radius, cfg) else 0
            if held >= dwell_steps:
                break
        if kk >= len(points):
            break
        step = paper_step(pos, centre, params)
        vel = limit_acceleration_rows(step.velocity, vel, _limit(cfg.vehicle_a_max), dt)
        new_pos = pos + vel * dt
        if paper_converged(step, new_pos, params):
            if kk == 0:
                converged_at = (rec.count - 1) * dt
            kk += 1
        pos = new_pos
    tr = rec.trajectory(cfg, name, seed, path, 0)
    tr.appendix_converged_s = converged_at
    return tr
