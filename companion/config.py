"""The companion's config file (``swarm companion --config FILE --vehicle-id N``)."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from companion.bus.security import ZenohSecurity
from companion.bus.zenoh_threads import Threads
from companion.law.params import DistributedParams
from companion.mission.spec import MissionSpec
from companion.publish_rule import PublishEvery, publish_gap_problem, resolve_publish_every
from companion.safety import SafetyConfig
from swarm_common.logs import LogLevel

# A Zenoh locator: protocol/address, e.g. tcp/127.0.0.1:7447 (Zenoh itself reads the rest).
Endpoint = Annotated[str, Field(pattern=r"^[a-z][a-z0-9-]*/\S+$", max_length=256)]


class _Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Origin(_Section):
    """The swarm frame's origin: every vehicle's position is shared relative to it."""

    lat: float = Field(47.397742, ge=-90, le=90)
    lon: float = Field(8.545594, ge=-180, le=180)
    alt: float = Field(488.0, ge=-500, le=9000, description="m AMSL")


Gossip = Literal["off", "on", "routers"]  # see companion.bus.zenoh_bus.gossip_entries


class ZenohConfig(_Section):
    mode: Literal["peer", "client"] = "peer"
    listen: list[Endpoint] = Field(default_factory=list, description='e.g. ["tcp/127.0.0.1:7447"]')
    connect: list[Endpoint] = Field(default_factory=list)
    multicast_scouting: bool = False
    lease_ms: int = Field(2000, ge=500, le=60000, description="a silent peer is noticed after this")
    open_timeout_ms: int = Field(
        10000, ge=500, le=60000,
        description="an endpoint that does not answer is given up after this (then the next)",
    )  # fmt: skip
    gossip: Gossip = Field(
        "routers",
        description="routers: gossip on, but only routers heard of are dialed (a pair's link "
        "is dialed from one end: zenoh#2806); off: no gossip, only `connect` dialed; on: "
        "Zenoh's default, every peer heard of dialed too, for partial connect lists "
        "(docs/deployment.md)",
    )
    security: ZenohSecurity = Field(default_factory=ZenohSecurity)
    threads: Threads = Field(
        "lean",
        description="lean: Zenoh's accept and dial runtimes handed over to its receive "
        "runtime (one thread fewer woken per sample); zenoh: Zenoh's defaults. Sets "
        "ZENOH_RUNTIME at start unless it is set already (docs/companion.md)",
    )
    reopen_after: float = Field(
        5.0, ge=0, le=600,
        description="s a vehicle that holds its presence token may send nothing (while others "
        "are heard) before the session is re-opened; 0: never (docs/reliability.md)",
    )  # fmt: skip


class AutopilotConfig(_Section):
    driver: Literal["pymavlink", "mavsdk"] = Field(
        "pymavlink", description="pymavlink (our own link) or MAVSDK's plugins"
    )
    yaw: Literal["hold", "velocity"] = Field(
        "hold", description="hold the heading, or turn it along the horizontal velocity"
    )
    url: str = Field(
        "udpin:127.0.0.1:14540", min_length=1, description="pymavlink connection string"
    )
    system_id: int | None = Field(
        None, ge=1, le=255, description="the autopilot's; default: vehicle id + 1 (PX4 SITL)"
    )
    component_id: int = Field(191, ge=1, le=255, description="ours: MAV_COMP_ID_ONBOARD_COMPUTER")
    command_timeout: float = Field(0.5, gt=0)
    command_retries: int = Field(3, ge=0, le=100)
    link_timeout: float = Field(3.0, gt=0, description="s without any autopilot message: lost")
    position_rate_hz: float = Field(
        50.0, ge=1.0, le=200.0,
        description="Hz of the position reports asked for (GLOBAL_POSITION_INT, the one read): "
        "a neighbour's reaction waits up to one report interval (docs/benchmarks, session 9); "
        "PX4's own onboard rate; lower it on a slow serial link",
    )  # fmt: skip
    tlog: str | None = Field(None, description="MAVLink telemetry log (.tlog), both ways")
    on_companion_loss: Literal["hold", "land"] = Field(
        "land",
        description="what the autopilot is set up to do, before arming, when this companion "
        "falls silent (docs/companion.md, 'When the companion dies')",
    )
    signing_key: str | None = Field(
        None,
        min_length=1,
        max_length=4096,
        description="MAVLink 2 signing key file (64 hex digits, mode 0600); {id}: vehicle id",
    )

    @model_validator(mode="after")
    def _signing_possible(self) -> AutopilotConfig:
        if self.signing_key is not None and self.driver == "mavsdk":
            raise ValueError(
                "autopilot.signing_key needs driver pymavlink: MAVSDK cannot sign MAVLink "
                "(see docs/security.md, MAVLink)"
            )
        return self


class NeighbourChecks(_Section):
    """What a neighbour's state may claim before it is refused (see companion.plausibility)."""

    area_margin: float = Field(
        300.0, gt=0, description="m: the operating area is the path's bounding box grown by this"
    )
    vehicle_speed: float = Field(
        15.0, gt=0, description="m/s a vehicle may really fly (its autopilot's RTL, say)"
    )
    speed_factor: float = Field(1.5, ge=1.0, description="tolerated over-speed")
    jump_margin: float = Field(5.0, ge=0, description="m beyond what the speed allows")
    arc_margin: float = Field(5.0, ge=0, description="m of arc beyond what the centre allows")
    ring_margin: float = Field(0.5, gt=0, description="× R off its circle while in transit")


class SilentVehicles(_Section):
    """How a vehicle whose companion fell silent is kept clear of (see companion.ghosts)."""

    coast: float = Field(1.0, ge=0, le=30, description="s it may fly on at its last velocity")
    drift: float = Field(0.3, ge=0, le=10, description="m/s its position uncertainty grows")
    max_margin: float = Field(15.0, ge=0, le=500, description="m: the uncertainty's cap")
    keep_slot: float = Field(
        10.0, ge=0, le=600,
        description="s a silent ring member still counts in the ring (its slot kept empty)",
    )  # fmt: skip


class CompanionConfig(_Section):
    swarm: str = Field("alpha", pattern=r"^[A-Za-z0-9_-]+$")
    rate_hz: float = Field(20.0, ge=5.0, le=100.0, description="control loop (never below 5 Hz)")
    formation_altitude: float = Field(10.0, gt=0, description="m above the swarm origin")
    climb_speed: float = Field(1.5, gt=0)
    auto_start: bool = Field(False, description="climb and form without waiting for 'start'")
    on_arrival: Literal["hold", "land"] = "hold"
    stale_after: float = Field(1.0, gt=0, description="s until a silent neighbour is dropped")
    rejoin_listen: float = Field(
        5.0, ge=0, le=60,
        description="s a restarted daemon whose vehicle is in the air listens for a flying "
        "swarm to rejoin before it holds",
    )  # fmt: skip
    extrapolate: bool = True
    early_tick: bool = Field(
        True, description="an urgent neighbour state runs one early tick (≤ 1 per period)"
    )
    neighbour_checks: NeighbourChecks = Field(default_factory=NeighbourChecks)
    ring_grace: float = Field(
        5.0, ge=0, le=600,
        description="s a vehicle out of the formation (holding, landing) keeps its ring slot",
    )  # fmt: skip
    silent_vehicles: SilentVehicles = Field(default_factory=SilentVehicles)
    origin: Origin = Field(default_factory=Origin)
    law: DistributedParams = Field(
        default_factory=lambda: DistributedParams(
            radius=20.0, comm_range=200.0, v_max=5.0, a_max=3.0, safety_distance=3.0
        )
    )
    mission: MissionSpec = Field(default_factory=MissionSpec)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)
    autopilot: AutopilotConfig = Field(default_factory=AutopilotConfig)
    zenoh: ZenohConfig = Field(default_factory=ZenohConfig)
    publish_every: PublishEvery = Field(
        "auto",
        description="publish our state every N-th tick (1..10), and at once when it departs "
        "from the last one's prediction, changes phase or flags, or enters a neighbour's "
        "influence distance (1: every tick); auto: the largest N with states at most 0.1 s "
        "apart (2 at 20 Hz, 1 at 10 Hz, 5 at 50 Hz; docs/companion.md)",
    )
    publish_repeat: bool = Field(
        False,
        description="under publish_every > 1, publish an urgent or changed state once more "
        "on the next tick (a receiver that lost it hears the change then)",
    )
    tick_log: str | None = Field(None, description="JSON lines, one per tick ({id} is replaced)")
    state_dir: str | None = Field(
        None,
        min_length=1,
        max_length=4096,
        description="folder kept across restarts (the operator command ids obeyed; {id} is "
        "replaced; default $XDG_STATE_HOME/swarm-companion/<swarm>/vehicle<id>)",
    )
    tick_log_every: int = Field(
        1, ge=1, le=1000, description="write every N-th tick (and every state change, early tick)"
    )
    log_level: LogLevel = Field("info", description="debug, info, warning or error (-v/-q move it)")

    @property
    def publish_every_n(self) -> int:
        """The N ``publish_every`` means at ``rate_hz`` (``auto`` resolved)."""
        return resolve_publish_every(self.publish_every, self.rate_hz, self.stale_after)

    @model_validator(mode="after")
    def _flyable(self) -> CompanionConfig:
        """The mission fits the vehicles' speed and the geofence."""
        fence = self.safety.geofence
        if not fence.min_alt <= self.formation_altitude <= fence.max_alt:
            raise ValueError(
                f"formation_altitude {self.formation_altitude:g} m is outside the geofence's "
                f"{fence.min_alt:g}..{fence.max_alt:g} m"
            )
        every = self.publish_every_n
        gap = publish_gap_problem(every, 1.0 / self.rate_hz, self.stale_after)
        if gap is not None:
            written = "" if self.publish_every == every else f" ({self.publish_every})"
            raise ValueError(f"publish_every {every}{written} at {self.rate_hz:g} Hz: {gap}")
        if self.law.response_lag != self.safety.response_lag:
            raise ValueError(
                f"law.response_lag {self.law.response_lag:g} s and safety.response_lag "
                f"{self.safety.response_lag:g} s differ: the law's separation guard and the "
                "safety filter's must allow for the same autopilot"
            )
        if self.mission.transit_speed >= self.law.v_max:
            raise ValueError(
                f"mission.transit_speed {self.mission.transit_speed:g} m/s must be below "
                f"law.v_max {self.law.v_max:g} m/s (the circle would leave its vehicles behind)"
            )
        if fence.centre is not None and fence.radius is not None:
            points = self.mission.path.build().waypoints
            reach = float(np.hypot(*(points - np.asarray(fence.centre)).T).max())
            if reach + self.law.radius > fence.radius:
                raise ValueError(
                    f"the circle around the path reaches {reach + self.law.radius:.0f} m from "
                    f"the geofence centre; safety.geofence.radius is {fence.radius:g} m"
                )
        return self
