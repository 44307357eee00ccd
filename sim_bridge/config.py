"""Fleet files (``swarm sim --config FILE``): vehicles, homes, ports, faults."""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from sim_bridge.param_ranges import check_params
from swarm_common.logs import LogLevel

PersonaName = Literal["px4", "ardupilot"]
FaultKind = Literal[
    "link_loss",
    "link_latency",
    "telemetry_freeze",
    "gps_loss",
    "battery_low",
    "motor_failure",
    "reboot",
]


class _Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Origin(_Section):
    """The shared geodetic origin; each home is an offset from it (PX4 SITL's default)."""

    lat: float = Field(47.397742, ge=-90, le=90)
    lon: float = Field(8.545594, ge=-180, le=180)
    alt: float = Field(488.0, ge=-500, le=9000, description="metres AMSL")


class Homes(_Section):
    """Where the vehicles stand at boot, as north/east offsets from the origin."""

    layout: Literal["grid", "circle", "random_box"] = "grid"
    # At most 100 km: the simulator flies in one tangent plane at the origin.
    spacing: float = Field(5.0, gt=0, le=1e5, description="grid: metres between neighbours")
    radius: float = Field(20.0, gt=0, le=1e5, description="circle: metres")
    size: float = Field(100.0, gt=0, le=1e5, description="random_box: side, metres")
    min_spacing: float = Field(3.0, ge=0, description="random_box: metres")
    seed: int = Field(0, ge=0)


class Ports(_Section):
    """PX4 SITL's convention by default: vehicle i binds 14580+i, sends to 14540+i."""

    host: str = Field(
        "127.0.0.1", min_length=1, max_length=253, description="where the API and GCS peers listen"
    )
    bind: str = Field(
        "127.0.0.1", min_length=1, max_length=253, description="address the vehicles bind"
    )
    api_local: int = Field(14580, ge=1, le=65535)
    api_remote: int = Field(14540, ge=1, le=65535)
    gcs_local: int | None = Field(18570, ge=1, le=65535, description="None: no GCS link")
    gcs_remote: int = Field(14550, ge=1, le=65535)
    tcp: int | None = Field(None, ge=1, le=65535, description="ArduPilot-style TCP base: +10·i")
    hosts: list[str] | None = Field(
        None, description="per-vehicle API peer address (vehicle i: hosts[i]); None: host"
    )

    def api_host(self, vehicle: int) -> str:
        """Where vehicle ``vehicle``'s API peer (its companion) listens."""
        if self.hosts and vehicle < len(self.hosts):
            return self.hosts[vehicle]
        return self.host


class FaultSpec(_Section):
    """A fault switched on at ``at`` seconds, and off after ``duration`` (None: stays)."""

    vehicle: int = Field(ge=0)
    kind: FaultKind
    at: float = Field(0.0, ge=0)
    duration: float | None = Field(None, gt=0)
    value: float | None = Field(None, ge=0, description="link_loss: probability; link_latency: s")

    @model_validator(mode="after")
    def _value_fits(self) -> FaultSpec:
        if self.kind == "link_loss" and self.value is not None and self.value > 1:
            raise ValueError(f"link_loss value is a probability, 0..1 (got {self.value:g})")
        return self


class Signing(_Section):
    """MAVLink 2 signing (docs/sim_bridge.md, "Signing"): one key file per vehicle."""

    key: str | None = Field(
        None,
        min_length=1,
        max_length=4096,
        description="key file per vehicle, {id} = its index (e.g. keys/vehicle{id}.mavlink.key)",
    )
    unsigned_links: list[Literal["api", "gcs", "tcp"]] = Field(
        default_factory=list, description="links where signing is not required"
    )


class Realism(_Section):
    """Take-off drift and velocity tracking error (sim_bridge.realism); off by default, so
    that tests and benchmarks see the clean model. Unset numbers are the persona's."""

    enabled: bool = False
    takeoff_drift: float | None = Field(None, ge=0, le=20, description="m sideways per take-off")
    drift_time: float | None = Field(None, gt=0, le=120, description="s from lift-off")
    tracking_noise: float | None = Field(None, ge=0, le=5, description="m/s, std per axis")
    noise_tau: float | None = Field(None, gt=0, le=60, description="s, its correlation time")
    seed: int = Field(0, ge=0, description="with the system id, each vehicle's generator")


class Tap(_Section):
    capacity: int = Field(200_000, ge=0, description="records kept in memory (0: none)")
    file: str | None = Field(None, description="also write JSON lines here")


def _distinct_hosts(p: Ports) -> bool:
    """The vehicles bind one specific address and every peer listens on another."""
    try:
        bind, host = ipaddress.ip_address(p.bind), ipaddress.ip_address(p.host)
    except ValueError:  # a name may resolve to the bound address
        return False
    return not (p.hosts or bind.is_unspecified or host.is_unspecified or bind == host)


class FleetConfig(_Section):
    """A simulated fleet."""

    # System ids are one byte, and 245 (MAVSDK) and 255 (QGC, MAVProxy) are ground
    # stations': vehicle i has id i+1, so one MAVLink network holds at most 244.
    vehicles: int = Field(1, ge=1, le=244)
    persona: PersonaName = "px4"
    personas: dict[Annotated[int, Field(ge=0)], PersonaName] = Field(
        default_factory=dict, description="per-vehicle override"
    )
    origin: Origin = Field(default_factory=Origin)
    homes: Homes = Field(default_factory=Homes)
    ports: Ports = Field(default_factory=Ports)
    physics_rate: float = Field(50.0, gt=0, le=1000, description="Hz of simulated time")
    speed: float = Field(1.0, gt=0, le=100, description="simulated seconds per wall second")
    ready_after: float | None = Field(None, ge=0, description="s to ready; default per persona")
    reboot_time: float = Field(3.0, gt=0)
    params: Annotated[dict[str, float], AfterValidator(check_params)] = Field(
        default_factory=dict, description="parameter overrides (sim_bridge.param_ranges)"
    )
    faults: list[FaultSpec] = Field(default_factory=list)
    tap: Tap = Field(default_factory=Tap)
    signing: Signing = Field(default_factory=Signing)
    control_port: int | None = Field(None, ge=1, le=65535, description="UDP JSON control, loopback")
    control_token: Path | None = Field(
        None, description="file (mode 0600) with the control port's secret; None: a fresh one"
    )
    workers: int | None = Field(
        None, ge=1, le=16, description="simulator processes sharing the fleet; None: automatic"
    )
    max_speed_xy: float = Field(12.0, gt=0)
    max_accel_xy: float = Field(5.0, gt=0)
    max_climb: float = Field(3.0, gt=0)
    max_descent: float = Field(1.5, gt=0)
    noise_pos: float = Field(0.0, ge=0)
    noise_vel: float = Field(0.0, ge=0)
    battery_minutes: float = Field(
        25.0, gt=0, le=1440, description="minutes of hover on a full charge (then: battery low)"
    )
    realism: Realism = Field(default_factory=Realism)
    log_level: LogLevel = Field("info", description="debug, info, warning or error (-v/-q move it)")
    seed: int = Field(0, ge=0)

    @model_validator(mode="after")
    def _consistent(self) -> FleetConfig:
        for i in self.personas:
            if i >= self.vehicles:
                raise ValueError(
                    f"personas: vehicle {i} does not exist (vehicles = {self.vehicles})"
                )
        for f in self.faults:
            if f.vehicle >= self.vehicles:
                raise ValueError(f"faults: vehicle {f.vehicle} does not exist")
        self._ports_apart()
        return self

    def _ports_apart(self) -> None:
        """No two endpoints on one UDP port: with PX4's 14540+i, vehicle 10's API port would
        be the GCS port 14550, and its client would hear every vehicle. The vehicles' own
        ports (at ``bind``) and their peers' (at ``host``) can share numbers only when the
        two are different literal addresses of no wildcard (e.g. 127.0.0.1 and 127.0.0.2)."""
        p, n = self.ports, self.vehicles
        local = {"ports.api_local": (p.api_local, n)}
        remote = {"ports.api_remote": (p.api_remote, n)}
        if p.gcs_local is not None:
            local["ports.gcs_local"] = (p.gcs_local, n)
            remote["ports.gcs_remote"] = (p.gcs_remote, 1)
        groups = [local, remote] if _distinct_hosts(p) else [{**local, **remote}]
        for ranges in groups:
            items = list(ranges.items())
            for i, (a, (a0, an)) in enumerate(items):
                for b, (b0, bn) in items[i + 1 :]:
                    if a0 < b0 + bn and b0 < a0 + an:
                        raise ValueError(
                            f"{a} {a0}..{a0 + an - 1} overlaps {b} {b0}..{b0 + bn - 1} for "
                            f"{n} vehicles: move one of them"
                        )

    @model_validator(mode="after")
    def _ports_fit(self) -> FleetConfig:
        """Every vehicle's port numbers exist (a base port near 65535 runs out)."""
        p, last = self.ports, self.vehicles - 1
        bases = {"ports.api_local": p.api_local, "ports.api_remote": p.api_remote}
        if p.gcs_local is not None:
            bases["ports.gcs_local"] = p.gcs_local
        if p.tcp is not None:
            bases["ports.tcp"] = p.tcp + 9 * last  # +10·i
        for key, base in bases.items():
            if base + last > 65535:
                raise ValueError(f"{key}: vehicle {last} would need port {base + last} > 65535")
        # Discs of diameter min_spacing in a (size + min_spacing) square cover at most the
        # densest packing's π/√12 of its area.
        h = self.homes
        # (the ratio capped: a tiny min_spacing would overflow the square)
        ratio = min(h.size / h.min_spacing, 1e6) if h.min_spacing > 0 else 1e6
        packed = 1.1548 * (ratio + 1.0) ** 2
        if h.layout == "random_box" and self.vehicles > packed:
            raise ValueError(
                f"homes: {self.vehicles} vehicles cannot stand {h.min_spacing:g} m apart "
                f"in a {h.size:g} m box"
            )
        return self

    def persona_of(self, i: int) -> PersonaName:
        return self.personas.get(i, self.persona)
