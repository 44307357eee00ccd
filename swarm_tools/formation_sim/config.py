"""Config of the offline formation simulator (``swarm formation --config FILE``)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from companion.law.params import DistributedParams, LawParams, PaperParams
from companion.mission.spec import MissionSpec, SinePathSpec
from companion.publish_rule import PublishEvery, publish_gap_problem, resolve_publish_every
from swarm_common.config import FramePoint
from swarm_common.logs import LogLevel

# Mission names become folder names under --out.
MissionName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")]
MAX_STEPS = 10_000_000


class _Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class StartBox(_Section):
    """Seeded random starts in a square next to the first path point, like the paper's.

    The paper draws ``round(rand(N,2)*100)`` with the path starting at (0, 0): the box's
    corner sits on the first point. Vehicles are drawn at least ``min_spacing`` apart (the
    law's safety distance by default), as any real take-off layout is.
    """

    size: float = Field(100.0, gt=0, le=1e6, description="side of the box, metres")
    offset: FramePoint = Field((0.0, 0.0), description="box corner − first path point")
    min_spacing: float | None = Field(None, ge=0, description="metres; default safety distance")
    rounded: bool = Field(
        False, description="the paper's exact start: round(rand(N,2)*size), no minimum spacing"
    )


class Comms(_Section):
    """Neighbour messages: update rate, delay, loss and jitter."""

    update_rate: float | None = Field(None, gt=0, description="Hz; default every step")
    update_jitter: float = Field(0.0, ge=0, lt=1, description="± fraction of the update period")
    delay: float = Field(0.0, ge=0, description="seconds from publish to receipt")
    delay_jitter: float = Field(0.0, ge=0, description="extra uniform delay up to this, seconds")
    loss: float = Field(0.0, ge=0, lt=1, description="probability each message is lost")
    stale_after: float = Field(3.0, gt=0, description="seconds until a silent neighbour is dropped")
    extrapolate: bool = Field(True, description="advance neighbour positions by velocity × age")
    publish_every: PublishEvery = Field(
        1,
        description="send the state every N-th update (1..10), and at once when urgent or "
        "changed (the companion's publish_every; 1: every update, the default here, where "
        "the companion's is auto; auto: the largest N with states at most 0.1 s apart)",
    )
    publish_repeat: bool = Field(
        False,
        description="under publish_every > 1, send an urgent or changed state once more at "
        "the next update (the companion's publish_repeat)",
    )

    @model_validator(mode="after")
    def _heard_in_time(self) -> Comms:
        if self.update_rate is not None and self.publish_every != "auto":
            _check_publish_gap(self.publish_every, 1.0 / self.update_rate, self.stale_after)
        return self


def _check_publish_gap(every: int, period: float, stale_after: float, key: str = "") -> None:
    """The companion's rule (:func:`~companion.publish_rule.publish_gap_problem`)."""
    gap = publish_gap_problem(every, period, stale_after)
    if gap is not None:
        raise ValueError(f"{key}publish_every {every} × {period:g} s between updates: {gap}")


class Removal(_Section):
    """A vehicle that leaves the swarm (stops and falls silent) at a given time."""

    vehicle: int = Field(ge=0)
    at: float = Field(ge=0, description="seconds")


class Thresholds(_Section):
    """What counts as formed, and as keeping the shape in transit (issue 2 §5)."""

    formed_gap_cv: float = Field(0.02, gt=0)
    formed_radius_rms: float = Field(0.01, gt=0, description="× R")
    dwell: float = Field(10.0, gt=0, description="seconds the formed shape must hold")
    transit_gap_cv: float = Field(0.05, gt=0)
    transit_centroid: float = Field(0.05, gt=0, description="× R, centroid to path")
    formed_min_separation: float = Field(0.9, ge=0, description="× ideal chord, once formed")


class FormationSimConfig(_Section):
    """One offline experiment: law, missions, swarm size, time step, comms, seeds."""

    mode: Literal["paper", "distributed"] = "distributed"
    distributed: DistributedParams = Field(default_factory=DistributedParams)
    paper: PaperParams = Field(default_factory=PaperParams)
    missions: dict[MissionName, MissionSpec] = Field(
        default_factory=lambda: {"line": MissionSpec(), "sine": MissionSpec(path=SinePathSpec())},
        min_length=1,
    )
    n: int = Field(25, ge=2, le=2000, description="number of vehicles")
    log_level: LogLevel = Field("info", description="debug, info, warning or error (-v/-q move it)")
    dt: float = Field(1.0, gt=0, le=5, description="simulation step, seconds")
    vehicle_a_max: float | None = Field(None, gt=0, description="vehicle accel limit, m/s²")
    vehicle_tau: float = Field(
        0.0, ge=0, description="s, velocity tracking lag of the autopilot (0: none; sim_bridge 0.3)"
    )
    comms: Comms = Field(default_factory=Comms)
    start: StartBox = Field(default_factory=StartBox)
    removals: list[Removal] = Field(default_factory=list)
    thresholds: Thresholds = Field(default_factory=Thresholds)
    seed: int = Field(0, ge=0, le=2**62, description="first seed")
    seeds: int = Field(1, ge=1, le=100000, description="number of seeded starts")
    max_time: float = Field(3000.0, gt=0, description="seconds of simulated time per run")
    paper_min_steps: int = Field(
        20_000, ge=0, le=MAX_STEPS,
        description="paper mode runs at least this many steps (or until the path ends)",
    )  # fmt: skip
    form_only: bool = Field(False, description="stop each run once formed (no transit)")

    @model_validator(mode="before")
    @classmethod
    def _law_knows_the_vehicle(cls, data: Any) -> Any:
        """Unless set, the law's guard allows for the simulated vehicle's lag and, the own
        state being exact offline, for no report age."""
        if not isinstance(data, dict):
            return data
        law = data.get("distributed", {})
        known = {"response_lag": data.get("vehicle_tau", 0.0), "report_age": 0.0}
        if isinstance(law, DistributedParams):  # given as a model: fill what it left unset
            unset = {k: v for k, v in known.items() if k not in law.model_fields_set}
            data = {**data, "distributed": law.model_copy(update=unset)}
        elif isinstance(law, dict):
            data = {**data, "distributed": {**known, **law}}
        return data

    @property
    def update_period(self) -> float:
        """s between a vehicle's updates (at most one a step)."""
        rate = self.comms.update_rate
        return max(self.dt, 1.0 / rate if rate else self.dt)

    @property
    def publish_every_n(self) -> int:
        """The N ``comms.publish_every`` means at :attr:`update_period` (auto resolved)."""
        c = self.comms
        return resolve_publish_every(c.publish_every, 1.0 / self.update_period, c.stale_after)

    @model_validator(mode="after")
    def _consistent(self) -> FormationSimConfig:
        law = self.distributed
        if law.guidance_rate * self.dt > 1.0:
            raise ValueError(
                f"distributed.guidance_rate × dt must be ≤ 1 for a stable step "
                f"(got {law.guidance_rate} × {self.dt})"
            )
        comms = self.comms
        _check_publish_gap(self.publish_every_n, self.update_period, comms.stale_after, "comms.")
        if self.max_time / self.dt > MAX_STEPS:
            raise ValueError(f"max_time / dt must be at most {MAX_STEPS} steps")
        spacing = self.start.min_spacing
        spacing = law.safety_distance if spacing is None else spacing
        if (
            not self.start.rounded
            and spacing > 0
            and self.n > 1.1548 * (min(self.start.size / spacing, 1e6) + 1.0) ** 2
        ):
            raise ValueError(
                f"start: {self.n} vehicles cannot start {spacing:g} m apart "
                f"in a {self.start.size:g} m box"
            )
        for r in self.removals:
            if r.vehicle >= self.n:
                raise ValueError(f"removals: vehicle {r.vehicle} does not exist (n = {self.n})")
        return self

    def law(self) -> LawParams:
        """Parameters of the selected mode."""
        return self.paper if self.mode == "paper" else self.distributed

    @property
    def radius(self) -> float:
        return self.law().radius

    @property
    def v_max(self) -> float:
        return self.law().v_max
