"""The fleet file (``swarm fleet --config FILE``): simulator, companion template, Zenoh layout.

One origin serves the simulator and every companion, so the shared swarm frame is the
same on both sides. Per-vehicle settings (MAVLink URL, Zenoh endpoints, logs) are filled
in by the launcher; everything else in ``companion`` is the file every companion reads.
With ``autopilots: external`` no simulator is started: vehicle i's companion dials
``urls[i]`` (else ``companion.autopilot.url``) and expects system id ``system_ids[i]``
(else ``companion.autopilot.system_id``): real autopilots or SITL started by someone else.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from companion.bus.security import ZenohSecurity
from companion.config import CompanionConfig
from sim_bridge.config import FleetConfig
from swarm_common.identities import mavlink_key_path
from swarm_common.logs import LogLevel
from swarm_tools.formation_sim.config import Thresholds


class _Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class ZenohLayout(_Section):
    """How the companions meet: a full peer mesh, or clients of ``routers`` Zenoh router
    processes meshed with each other (each client knows every router and fails over)."""

    topology: Literal["peer", "router"] = "peer"
    host: str = Field("127.0.0.1", min_length=1, max_length=253)
    base_port: int = Field(
        7450, ge=1024, le=65000,
        description="router k: base_port + k; peer i: base_port + 1 + i",
    )  # fmt: skip
    security: Literal["tls", "plain"] = Field(
        "tls", description="tls: mutual TLS and access control with the fleet's own keys"
    )
    keys: str | None = Field(
        None, description="keys directory (made if missing); default: keys/<swarm name>"
    )
    hosts: list[str] | None = Field(
        None, description="peer: vehicle i listens on hosts[i] (one host each); None: host"
    )
    routers: int = Field(1, ge=1, le=7, description="router: how many routers (meshed)")
    router_hosts: list[Annotated[str, Field(min_length=1, max_length=253)]] | None = Field(
        None, description="router k listens on router_hosts[k] (one each); None: host"
    )

    @model_validator(mode="after")
    def _routers(self) -> ZenohLayout:
        if self.topology == "peer" and (self.routers != 1 or self.router_hosts is not None):
            raise ValueError("routers and router_hosts are for topology: router")
        if self.router_hosts is not None and len(self.router_hosts) != self.routers:
            raise ValueError(
                f"router_hosts has {len(self.router_hosts)} entries for {self.routers} routers"
            )
        return self

    def router_host(self, router: int = 0) -> str:
        return self.router_hosts[router] if self.router_hosts else self.host

    def router_endpoint(self, router: int = 0) -> str:
        return f"tcp/{self.router_host(router)}:{self.base_port + router}"

    def router_endpoints(self, first: int = 0) -> list[str]:
        """Every router's endpoint, starting at router ``first % routers`` (then in turn):
        a client tries them in this order, at start and whenever its router is lost."""
        k = self.routers
        return [self.router_endpoint((first + j) % k) for j in range(k)]

    def router_ids(self) -> list[int]:
        """The routers' ids (certificate CN ``router<k>``); none for a peer mesh."""
        return list(range(self.routers)) if self.topology == "router" else []

    def router_name(self, router: int) -> str:
        """The launcher's name of router ``router``'s process: ``router`` when there is
        one, else ``router<k>``."""
        return "router" if self.routers == 1 else f"router{router}"

    def router_names(self) -> list[str]:
        return [self.router_name(k) for k in self.router_ids()]

    def all_hosts(self) -> list[str]:
        """Every address this layout listens on (what the certificates must name)."""
        return list(dict.fromkeys([self.host, *(self.hosts or []), *(self.router_hosts or [])]))

    def peer_host(self, vehicle: int) -> str:
        if self.hosts and vehicle < len(self.hosts):
            return self.hosts[vehicle]
        return self.host

    def peer_endpoint(self, vehicle: int) -> str:
        return f"tcp/{self.peer_host(vehicle)}:{self.base_port + 1 + vehicle}"


class RestartPolicy(_Section):
    """What the launcher does when a companion ends in flight, like a service manager.

    ``on-failure`` restarts after a non-zero exit or a signal, ``always`` after any exit,
    ``no`` never. The k-th restart within ``window`` seconds waits ``delay · 2^k`` s (at
    most ``max_delay``); after ``max`` restarts within ``window`` the launcher gives up on
    the vehicle (config/systemd/swarm-companion@.service uses the same numbers)."""

    policy: Literal["no", "on-failure", "always"] = "on-failure"
    max: int = Field(5, ge=0, le=100, description="restarts allowed within window")
    window: float = Field(60.0, gt=0, le=3600, description="s over which restarts are counted")
    delay: float = Field(1.0, ge=0, le=60, description="s before the first restart")
    max_delay: float = Field(8.0, ge=0, le=300, description="s: cap of the growing delay")

    @model_validator(mode="after")
    def _cap_fits(self) -> RestartPolicy:
        if self.max_delay < self.delay:
            raise ValueError(f"max_delay {self.max_delay:g} is below delay {self.delay:g}")
        return self

    def restarts(self, code: int) -> bool:
        """Whether an exit with status ``code`` (negative: killed by that signal) restarts."""
        return self.policy == "always" or (self.policy == "on-failure" and code != 0)


class FleetRunConfig(_Section):
    """One simulated flight: N vehicles, each its own simulated autopilot and companion."""

    name: str = Field("fleet", pattern=r"^[A-Za-z0-9_-]+$")
    vehicles: int = Field(10, ge=1, le=244)
    persona: Literal["px4", "ardupilot"] = "px4"
    sim: FleetConfig = Field(
        default_factory=lambda: FleetConfig.model_validate({"tap": {"capacity": 0}}),
        description="simulator (vehicles and persona from above)",
    )
    companion: CompanionConfig = Field(default_factory=CompanionConfig)
    zenoh: ZenohLayout = Field(default_factory=ZenohLayout)
    start: Literal["operator", "auto"] = Field(
        "operator", description="operator: the launcher sends 'start' once all are ready"
    )
    ready_timeout: float = Field(120.0, gt=0, description="s for every vehicle to be ready")
    time_limit: float = Field(600.0, gt=0, description="s from start to the end of the path")
    linger: float = Field(3.0, ge=0, description="s of holding recorded after arrival")
    record_rate: float = Field(10.0, gt=0, le=100, description="Hz of the recording")
    thresholds: Thresholds = Field(default_factory=Thresholds)
    restart: RestartPolicy = Field(default_factory=RestartPolicy)
    mavlink_signing: bool = Field(
        True, description="sign every autopilot link with the fleet's per-vehicle keys"
    )
    report: bool = True
    animation: bool = True
    log_level: LogLevel = Field(
        "info", description="the launcher's (each companion's: companion.log_level)"
    )
    packed: int = Field(
        0, ge=0, le=244, description="rehearsal: K companions per process (0: a process each)"
    )
    autopilots: Literal["sim", "external"] = Field(
        "sim", description="sim: the launcher starts the simulator; external: it starts none"
    )
    urls: list[Annotated[str, Field(min_length=1, max_length=256)]] | None = Field(
        None, description="external: vehicle i's autopilot URL; None: companion.autopilot.url"
    )
    system_ids: list[Annotated[int, Field(ge=1, le=255)]] | None = Field(
        None, description="external: vehicle i's autopilot system id; None: the template's"
    )

    @model_validator(mode="before")
    @classmethod
    def _defaults(cls, data: Any) -> Any:
        """One origin: the companion's follows the simulator's unless given explicitly. The
        simulator keeps no wire tap unless asked (the recorder is the record here), and is
        checked with the fleet's own vehicle count and persona (so ports and faults are)."""
        if isinstance(data, dict):
            sim = data.get("sim") or {}
            comp = data.get("companion") or {}
            if isinstance(sim, dict) and isinstance(comp, dict):
                if "origin" in sim:
                    comp = {"origin": sim["origin"], **comp}
                sim = {"tap": {"capacity": 0}, **sim}
                n, persona = data.get("vehicles"), data.get("persona")
                if type(n) is int and 1 <= n <= 244:  # else the error is the fleet's own
                    sim["vehicles"] = n
                if persona in ("px4", "ardupilot"):
                    sim["persona"] = persona
                data = {**data, "sim": sim, "companion": comp}
        return data

    @model_validator(mode="after")
    def _external_lists(self) -> FleetRunConfig:
        if self.autopilots == "sim" and (self.urls is not None or self.system_ids is not None):
            raise ValueError("urls and system_ids are for autopilots: external")
        for key, given in (("urls", self.urls), ("system_ids", self.system_ids)):
            if given is not None and len(given) != self.vehicles:
                raise ValueError(f"{key} has {len(given)} entries for {self.vehicles} vehicles")
        if self.autopilots == "external" and self.urls is None and self.vehicles > 1:
            raise ValueError("autopilots: external with several vehicles needs urls, one each")
        if self.system_ids is not None and len(set(self.system_ids)) != len(self.system_ids):
            raise ValueError(f"system_ids repeat one: {self.system_ids}")
        return self

    @property
    def external(self) -> bool:
        """Whether the autopilots are someone else's (no simulator is started)."""
        return self.autopilots == "external"

    @model_validator(mode="after")
    def _signing_driver(self) -> FleetRunConfig:
        if self.mavlink_signing and self.companion.autopilot.driver == "mavsdk":
            raise ValueError(
                "mavlink_signing needs companion.autopilot.driver pymavlink (MAVSDK cannot "
                "sign, see docs/security.md, MAVLink): set mavlink_signing: false to fly unsigned"
            )
        return self

    def sim_config(self, keys: str = "keys") -> FleetConfig:
        """The simulator's file (``keys``: the keys directory, for the signing keys)."""
        data = {**self.sim.model_dump(), "vehicles": self.vehicles, "persona": self.persona}
        if self.mavlink_signing:
            signing = {**data["signing"], "key": str(Path(keys) / "vehicle{id}.mavlink.key")}
            data["signing"] = signing
        return FleetConfig.model_validate(data)

    def keys_dir(self) -> Path:
        """Where this fleet's keys live (``swarm monitor --config`` finds them there too)."""
        return Path(self.zenoh.keys) if self.zenoh.keys else Path("keys") / self.companion.swarm

    def security(self, keys: str) -> ZenohSecurity:
        """The swarm's Zenoh security for this flight's members, with keys in ``keys``."""
        z = self.zenoh
        if z.security == "plain":
            return ZenohSecurity(mode="plain")
        return ZenohSecurity(
            mode="tls", keys=keys, roster=list(range(self.vehicles)), routers=z.router_ids()
        )

    def dial_timeout_ms(self) -> int:
        """How long a companion or router dials an endpoint that answers nothing: with
        several routers at most one lease (a lost router's host answers nothing; Zenoh's
        10 s default would hold a client off that long), else ``open_timeout_ms``."""
        t = self.companion.zenoh
        if self.zenoh.topology == "router" and self.zenoh.routers > 1:
            return min(t.open_timeout_ms, t.lease_ms)
        return t.open_timeout_ms

    def companion_config(
        self,
        vehicle: int,
        tick_log: str | None,
        keys: str = "keys",
        tlog: str | None = None,
        state_dir: str | None = None,
    ) -> CompanionConfig:
        """The file companion ``vehicle`` is started with (``keys``: the keys directory;
        ``tlog``: its own MAVLink telemetry log, else the template's; ``state_dir``: what
        it keeps across restarts, unless the template names a folder)."""
        data = self.companion.model_dump()
        if tlog is not None:
            data["autopilot"]["tlog"] = tlog
        if state_dir is not None and data.get("state_dir") is None:
            data["state_dir"] = state_dir
        if self.external:  # the template's URL and id stand unless given per vehicle
            if self.urls is not None:
                data["autopilot"]["url"] = self.urls[vehicle]
            if self.system_ids is not None:
                data["autopilot"]["system_id"] = self.system_ids[vehicle]
        else:
            ports = self.sim.ports
            url = f"udpin:{ports.api_host(vehicle)}:{ports.api_remote + vehicle}"
            data["autopilot"]["url"] = url
            data["autopilot"]["system_id"] = vehicle + 1  # never another vehicle's autopilot
        data["auto_start"] = self.start == "auto"
        data["tick_log"] = tick_log
        if self.mavlink_signing:
            data["autopilot"]["signing_key"] = str(mavlink_key_path(keys, vehicle))
        z = self.zenoh
        if z.topology == "router":
            connect = z.router_endpoints(first=vehicle)  # spread over the routers, all known
            zen: dict[str, Any] = {"mode": "client", "listen": [], "connect": connect}
            zen["open_timeout_ms"] = self.dial_timeout_ms()
        else:  # a full mesh: each peer dials every one started before it
            zen = {
                "mode": "peer",
                "listen": [z.peer_endpoint(vehicle)],
                "connect": [z.peer_endpoint(j) for j in range(vehicle)],
            }
        zen["security"] = self.security(keys).model_dump()
        data["zenoh"] = {**data["zenoh"], **zen}
        return CompanionConfig.model_validate(data)

    def companion_hosts(self) -> dict[str, list[int]]:
        """The companion processes by name, with the vehicles each hosts: ``companion<i>``
        for one each, ``pack<j>`` for K each when ``packed``."""
        n, k = self.vehicles, self.packed
        if k == 0:
            return {f"companion{i}": [i] for i in range(n)}
        return {f"pack{j}": list(range(j * k, min(n, (j + 1) * k))) for j in range(-(-n // k))}

    def bound_ports(self) -> list[tuple[str, str, int, str]]:
        """Every port a child of this flight binds: ``(protocol, host, port, who)``."""
        p, n = self.sim.ports, self.vehicles
        out: list[tuple[str, str, int, str]] = []
        for k in self.zenoh.router_ids():
            z = self.zenoh
            out.append(("tcp", z.router_host(k), z.base_port + k, f"Zenoh {z.router_name(k)}"))
        if self.external:
            for i in range(n):
                bound = listened_port(self.companion_config(i, None).autopilot.url)
                if bound is not None:
                    out.append(("udp", *bound, f"companion{i} MAVLink"))
            return out + self._zenoh_ports()
        for i in range(n):
            out.append(("udp", p.bind, p.api_local + i, f"simulator, vehicle {i} API link"))
            if p.gcs_local is not None:
                out.append(("udp", p.bind, p.gcs_local + i, f"simulator, vehicle {i} GCS link"))
            if p.tcp is not None:
                out.append(("tcp", p.bind, p.tcp + 10 * i, f"simulator, vehicle {i} TCP"))
        if self.sim.control_port is not None:
            out.append(("udp", "127.0.0.1", self.sim.control_port, "simulator control"))
        for i in range(n):
            out.append(("udp", p.api_host(i), p.api_remote + i, f"companion{i} MAVLink"))
        return out + self._zenoh_ports()

    def _zenoh_ports(self) -> list[tuple[str, str, int, str]]:
        if self.zenoh.topology != "peer":
            return []
        return [
            ("tcp", self.zenoh.peer_host(i), self.zenoh.base_port + 1 + i,
             f"companion{i} Zenoh listen")
            for i in range(self.vehicles)
        ]  # fmt: skip

    def observer_endpoints(self) -> list[str]:
        """Where an operator station (recorder, monitor, launcher) connects."""
        if self.zenoh.topology == "router":
            return self.zenoh.router_endpoints()
        return [self.zenoh.peer_endpoint(i) for i in range(self.vehicles)]


def listened_port(url: str) -> tuple[str, int] | None:
    """``(host, port)`` a pymavlink URL binds (``udpin:H:P``, ``udp:H:P``); None otherwise
    (``udpout``, ``tcp``, a serial device: nothing of ours is bound)."""
    kind, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if kind not in ("udpin", "udp") or not port.isdigit() or not host:
        return None
    return host, int(port)
