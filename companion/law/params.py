"""Parameters of the two law modes, validated where they are built (YAML or code)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class PaperParams(_Frozen):
    """The seed paper's appendix, as printed (its MATLAB names in the descriptions)."""

    mode: Literal["paper"] = "paper"
    comm_range: float = Field(300.0, gt=0, description="Rc, metres")
    radius: float = Field(150.0, gt=0, description="C_C = Rd = 0.5·Rc, metres")
    v_max: float = Field(5.0, gt=0, description="Vmax, m/s")
    repulsion_constant: float = Field(10.0, gt=0, description="M")
    threshold_fraction: float = Field(0.15, gt=0, description="TH1..TH5 = 0.15·separation")


class DistributedParams(_Frozen):
    """The robust distributed law (the default for real drones)."""

    mode: Literal["distributed"] = "distributed"
    radius: float = Field(150.0, gt=0, description="circle radius R, metres")
    comm_range: float = Field(300.0, gt=0, description="communication range Rc, metres")
    v_max: float = Field(5.0, gt=0, description="horizontal speed limit, m/s")
    a_max: float | None = Field(None, gt=0, description="horizontal acceleration limit, m/s²")
    safety_distance: float = Field(5.0, ge=0, description="minimum separation, metres")
    response_lag: float = Field(
        0.3, ge=0, le=2, description="τ, s: the autopilot's velocity tracking time constant "
        "the separation guard allows for (PX4 ≈ 0.3 s)",
    )  # fmt: skip
    report_age: float = Field(
        0.05, ge=0, le=1, description="s: how old the own state the law sees is (the guard "
        "allows for it beside the period)",
    )  # fmt: skip
    guidance_rate: float = Field(1.0, gt=0, description="1/s: convergence rate to the slot")
    topology_rate: float = Field(1.0, ge=0, description="1/s: spacing spring to pred/succ")
    repulsion_gain: float = Field(5.0, ge=0, description="barrier force at half the influence")
    repulsion_influence: float = Field(
        2.0, ge=1, description="× safety distance (at most 0.9 × the target chord)"
    )
    threshold_fraction: float = Field(0.15, gt=0, description="α/β thresholds × spacing")
    hysteresis_release: float = Field(
        0.5, gt=0, lt=1, description="leave a mode at this × threshold"
    )
    formed_radius_tol: float = Field(0.01, gt=0, description="formed: |r − R| ≤ this × R")
    formed_radius_floor: float = Field(
        0.5, ge=0, description="m; the radius tolerance is never tighter (GPS noise, tracking lag)"
    )
    formed_gap_tol: float = Field(0.02, gt=0, description="formed: |gap − 2π/N| ≤ this × 2π/N")
    formed_release: float = Field(5.0, ge=1, description="unformed again past this × tolerance")
    formed_noise_tau: float = Field(
        10.0, gt=0, description="s over which the formed test's errors are averaged while formed"
    )
    formed_noise_margin: float = Field(
        3.0, ge=0, description="formed again within this × their RMS (tracking noise); 0: off"
    )
    range_tolerance: float = Field(1e-6, ge=0, description="neighbours count up to Rc·(1+this)")

    @model_validator(mode="after")
    def _safety_fits(self) -> DistributedParams:
        if self.safety_distance * self.repulsion_influence >= self.radius * 2.0:
            raise ValueError("safety_distance × repulsion_influence must be below the diameter")
        return self

    @property
    def guidance_gain(self) -> float:
        """Force per metre of slot error giving ``guidance_rate`` near the slot."""
        return self.guidance_rate * math.pi / (2.0 * self.v_max)

    @property
    def topology_gain(self) -> float:
        """Force per metre of spacing error giving ``topology_rate`` near equilibrium."""
        return self.topology_rate * math.pi / (2.0 * self.v_max)

    def desired_chord(self, n: int) -> float:
        """Chord between ring neighbours for ``n`` vehicles: 2R·sin(π/n)."""
        return 2.0 * self.radius * math.sin(math.pi / max(n, 2))


LawParams = PaperParams | DistributedParams
