"""The daemon's flight step: its neighbour table as the shared vehicle step's batch of one.

The offline simulator calls the same :func:`~companion.mission.vehicle_step.vehicle_step`
with the whole swarm; see that module for how neighbour ages are read. The daemon
publishes right after it updates, so a heard ``s`` leads its state by one period
(``s_lead = dt``), and a state's age is counted from its receipt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from companion.bus.codec import FORMED, LeadInfo, StateMsg
from companion.config import CompanionConfig
from companion.law import Egos
from companion.law.types import FloatArray
from companion.mission.avoidance import ObstaclePlan
from companion.mission.leader import NO_HOP, NO_LEADER, HeardLead, LeaderRule
from companion.mission.path import Path
from companion.mission.progress import Phase
from companion.mission.vehicle_step import Heard, Memory, StepResult, Transit, vehicle_step
from companion.neighbours import Entry


def heard_from(entries: list[Entry], now: float) -> Heard:
    """The table's entries as one ego's (1, K) view: one flat list of every entry's numbers,
    made into one array and sliced (ids, phases and flags are exact in float64)."""
    k = len(entries)
    values: list[float] = []
    put = values.extend
    extras = False  # some entry carries a leader view or a slot bearing
    for e in entries:
        m = e.msg
        pos, vel = m.pos, m.vel
        put((pos[0], pos[1], vel[0], vel[1], e.received, m.s, m.speed, m.vehicle, m.phase,
             m.flags & FORMED))  # fmt: skip
        extras = extras or m.lead is not None or m.slot is not None
    rows = np.array(values, dtype=np.float64).reshape(1, k, 10)
    ints = rows[..., 7:9].astype(np.int64)
    return Heard(
        pos=rows[..., 0:2].copy(), vel=rows[..., 2:4].copy(), ids=ints[..., 0].copy(),
        valid=np.ones((1, k), dtype=bool), age=np.maximum(0.0, now - rows[..., 4]),
        phase=ints[..., 1].copy(), s=rows[..., 5].copy(), speed=rows[..., 6].copy(),
        formed=rows[..., 9] != 0.0, lead=_heard_lead(entries) if extras else None,
        slot=_heard_slot([e.msg for e in entries]) if extras else None,
    )  # fmt: skip


def _heard_slot(msgs: list[StateMsg]) -> FloatArray | None:
    """The slot bearings the messages carry (1, K), NaN where one has none; None if none."""
    if all(m.slot is None for m in msgs):
        return None
    return np.array([[math.nan if m.slot is None else m.slot for m in msgs]], dtype=np.float64)


def _heard_lead(entries: list[Entry]) -> HeardLead | None:
    """The leader views the entries carry (an entry without one: no leader, no centre)."""
    if not any(e.msg.lead is not None for e in entries):
        return None
    k = len(entries)
    out = HeardLead.empty(1, k)
    for j, e in enumerate(entries):
        lead = e.msg.lead
        if lead is None:
            continue
        out.leader[0, j], out.age[0, j], out.hop[0, j] = lead.leader, lead.age, lead.hop
        out.centre[0, j], out.centre_vel[0, j] = lead.centre, lead.centre_vel
        out.known[0, j] = lead.known
    return out


def lead_info(memory: Memory, in_ring: bool) -> LeadInfo | None:
    """Our leader view for the state message: only while we fly the formation (a vehicle
    on the ground, whose view no longer ages, must not keep a dead leader alive)."""
    lead = memory.lead
    if lead is None or not in_ring:
        return None
    c, v = lead.centre[0], lead.centre_vel[0]
    return LeadInfo(
        (float(c[0]), float(c[1])), (float(v[0]), float(v[1])), int(lead.leader[0]),
        int(lead.hop[0]), bool(lead.known[0]), float(lead.age[0]),
    )  # fmt: skip


def slot_info(memory: Memory, in_ring: bool) -> float | None:
    """Our slot bearing for the state message (the ring relay, path mode): only while we
    fly the formation and have a finite one."""
    slot = memory.slot
    if slot is None or not in_ring or memory.lead is not None:
        return None
    value = float(slot[0])
    return value if math.isfinite(value) else None


def role_of(memory: Memory, vehicle: int) -> tuple[str, int | None, int | None]:
    """(role, leader, hop) for the status: ("", None, None) in path mode."""
    lead = memory.lead
    if lead is None:
        return "", None, None
    leader, hop = int(lead.leader[0]), int(lead.hop[0])
    role = "leader" if leader == vehicle else "follower"
    return role, None if leader == NO_LEADER else leader, None if hop == NO_HOP else hop


@dataclass(frozen=True)
class FlightStep:
    velocity: tuple[float, float]  # horizontal command, swarm frame
    memory: Memory
    result: StepResult


def flight_step(
    cfg: CompanionConfig,
    path: Path,
    vehicle: int,
    pos: FloatArray,
    base_velocity: FloatArray,
    heard: Heard,
    n_live: int,
    memory: Memory,
    dt: float,
    obstacles: ObstaclePlan | None = None,
    rule: LeaderRule | None = None,
    s_lead: float | None = None,
) -> FlightStep:
    """One vehicle's law and progress for this tick, among the neighbours ``heard``,
    clear of the map's ``obstacles``: ``dt`` the time this tick steps over, ``s_lead`` how
    far a heard ``s`` leads its state (the control period; default ``dt``)."""
    out = vehicle_step(
        Egos(pos[None, :2], base_velocity[None, :2], np.array([vehicle])), heard,
        np.array([n_live]), memory,
        Transit(path, cfg.mission.transit_speed, cfg.mission.transit_accel, obstacles), cfg.law,
        dt, s_lead=dt if s_lead is None else s_lead, extrapolate=cfg.extrapolate, rule=rule,
    )  # fmt: skip
    velocity = (float(out.velocity[0, 0]), float(out.velocity[0, 1]))
    return FlightStep(velocity, out.memory, out)


class Held(NamedTuple):
    """Why the centre does not move on: ``why`` names the cause (logged when it changes),
    ``detail`` this tick's figures."""

    why: str
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.why}: {self.detail}" if self.detail else self.why


def progress_held(result: StepResult, heard: Heard) -> Held | None:
    """Why our centre may not move on this tick (None: nothing holds it), in the terms of
    :func:`~companion.mission.progress.advance_progress`: we and both angular neighbours
    must call the neighbourhood formed."""
    law = result.law
    if int(result.memory.phase[0]) != Phase.TRANSIT:
        return None
    pred, succ = int(law.pred_id[0]), int(law.succ_id[0])
    if pred < 0 and succ < 0:
        return Held("no angular neighbour heard")
    if not bool(law.state.formed[0]):
        return Held(
            "own view not formed",
            f"radius error {float(law.radial_error[0]):.2f} m, "
            f"gap error {float(law.gap_error[0]):.3f}",
        )
    formed = dict(zip(heard.ids[0].tolist(), heard.formed[0].tolist(), strict=True))
    for role, vid in (("predecessor", pred), ("successor", succ)):
        if vid >= 0 and not formed.get(vid, True):
            return Held(f"{role} {vid} not formed")
    return None
