"""N simulated autopilots in one process, on one asyncio event loop.

Why asyncio and not threads: every vehicle is a few sockets and a little arithmetic per
physics step; one event loop multiplexes hundreds of sockets without locks, keeps the
order of events deterministic for a given input, and never contends for the GIL. The
physics runs at a fixed step of simulated time (``tick × dt``); with ``speed`` > 1 the loop
simply sleeps less between steps.
"""

from __future__ import annotations

import asyncio
import json
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim_bridge import telemetry
from sim_bridge.autopilot import Autopilot
from sim_bridge.config import FleetConfig
from sim_bridge.control import ControlGuard
from sim_bridge.faults import FaultSchedule, apply_fault
from sim_bridge.flight import Flight, SimAutopilotSettings
from sim_bridge.homes import home_offsets
from sim_bridge.link import MAX_TCP_CLIENTS, MavlinkLink, Outbox, TcpClientLink, bound_socket
from sim_bridge.personas import PERSONAS
from sim_bridge.realism import realism_numbers
from sim_bridge.signing import VehicleSigning
from sim_bridge.step_stats import StepStats
from sim_bridge.tcp_accept import Listener
from sim_bridge.vehicle import VehicleLimits
from sim_bridge.wiretap import WireTap
from swarm_common.fd_limit import Spare, open_file_limit
from swarm_common.geodesy import GeoPoint, ned_to_geodetic, ned_to_geodetic_many


class BindError(OSError):
    """A socket of the fleet could not be bound; the message names the port and its user."""

    def __init__(self, protocol: str, local: tuple[str, int], user: str, err: OSError) -> None:
        super().__init__(
            err.errno, f"{protocol} port {local[0]}:{local[1]} ({user}): {err.strerror or err}"
        )


@dataclass
class SimVehicle:
    """One vehicle: its autopilot and its links."""

    index: int
    autopilot: Autopilot
    links: dict[str, MavlinkLink] = field(default_factory=dict)
    signing: VehicleSigning = field(default_factory=lambda: VehicleSigning(None))

    @property
    def sysid(self) -> int:
        return self.autopilot.sysid


class Fleet:
    """Build with a config, ``await start()``, then ``await run(stop_event)``."""

    def __init__(
        self,
        cfg: FleetConfig,
        log: Callable[[str], None] = print,
        shard: range | None = None,
        line_buffered_tap: bool = False,
    ) -> None:
        """``shard``: the global vehicle indices this fleet hosts (a simulator worker's
        slice, :mod:`sim_bridge.shards`); all of them when None."""
        self.cfg = cfg
        self.log = log
        self.shard = range(cfg.vehicles) if shard is None else shard
        # Called with (behind_s, sim_time) instead of logging "running X s behind".
        self.behind_hook: Callable[[float, float], None] | None = None
        self.dt = 1.0 / cfg.physics_rate
        self.ticks = 0
        self.overruns = 0
        self.behind_s = 0.0  # wall time given up catching up: the simulated clock runs slow
        self._warned_behind = 0.0
        self.tap = WireTap(cfg.tap.capacity, cfg.tap.file, line_buffered_tap)
        self.vehicles: list[SimVehicle] = []
        self._transports: list[asyncio.BaseTransport] = []
        self._servers: list[Listener] = []
        self._spare: Spare | None = None  # held while vehicles serve TCP (tcp_accept)
        self._shed_logged = False
        self._faults = FaultSchedule(f for f in cfg.faults if f.vehicle in self.shard)
        self.all_ready_at: float | None = None
        self.step_stats: StepStats | None = None  # a benchmark's instrument (:meth:`run`)
        self._origins: np.ndarray | None = None
        self.outbox = Outbox()  # a step's UDP frames, sent at its end (:meth:`step`)
        self.control: ControlGuard | None = None  # the control port's guard, once bound

    def sim_time(self) -> float:
        return self.ticks * self.dt

    async def start(self) -> None:
        """Create the autopilots and bind every vehicle's sockets."""
        cfg = self.cfg
        origin = GeoPoint(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt)
        limits = VehicleLimits(
            max_speed_xy=cfg.max_speed_xy, max_accel_xy=cfg.max_accel_xy, max_climb=cfg.max_climb,
            max_descent=cfg.max_descent, noise_pos=cfg.noise_pos, noise_vel=cfg.noise_vel,
            battery_capacity_s=60.0 * cfg.battery_minutes,
        )  # fmt: skip
        loop = asyncio.get_running_loop()
        offsets = home_offsets(cfg.homes, cfg.vehicles)
        for i in self.shard:
            north, east = offsets[i]
            persona = PERSONAS[cfg.persona_of(i)]()
            ready_after = persona.ready_after if cfg.ready_after is None else cfg.ready_after
            settings = SimAutopilotSettings(
                ready_after=ready_after, gps_after=ready_after * persona.gps_share,
                reboot_time=cfg.reboot_time, physics_hz=cfg.physics_rate, limits=limits,
                seed=cfg.seed, realism=realism_numbers(cfg.realism, persona.realism),
                realism_seed=cfg.realism.seed,
            )  # fmt: skip
            home = ned_to_geodetic(north, east, 0.0, origin)
            ap = Autopilot(i + 1, persona, home, settings, self.sim_time())
            for name, value in cfg.params.items():
                if name in ap.params:
                    ap.params[name] = value
            signing = VehicleSigning.from_file(
                cfg.signing.key, i, cfg.persona_of(i), list(cfg.signing.unsigned_links)
            )
            vehicle = SimVehicle(i, ap, signing=signing)
            ports = cfg.ports
            api = await self._udp(
                loop,
                vehicle,
                "api",
                (ports.bind, ports.api_local + i),
                (ports.api_host(i), ports.api_remote + i),
            )
            # Vehicle i's streams start i/N of an interval late: the fleet's sends spread
            # over the steps of each interval instead of all landing in one.
            phase = i / cfg.vehicles
            streams = telemetry.Streams(persona.api_stream_hz, cfg.physics_rate, phase)
            ap.add_link("api", streams, api.send)
            if ports.gcs_local is not None:
                gcs = await self._udp(
                    loop,
                    vehicle,
                    "gcs",
                    (ports.bind, ports.gcs_local + i),
                    (ports.host, ports.gcs_remote),
                )
                streams = telemetry.Streams(persona.gcs_stream_hz, cfg.physics_rate, phase + 0.5)
                ap.add_link("gcs", streams, gcs.send)
            if ports.tcp is not None:
                await self._tcp(loop, vehicle, (ports.bind, ports.tcp + 10 * i))
            self.vehicles.append(vehicle)
        if cfg.control_port is not None:
            local = ("127.0.0.1", cfg.control_port)
            self.control, token_path = ControlGuard.open(cfg.control_token)
            guard = self.control
            try:
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _ControlProtocol(self, guard), local_addr=local
                )
            except OSError as err:
                raise BindError("udp", local, "control port", err) from err
            self._transports.append(transport)
            self.log(f"sim: control port 127.0.0.1:{cfg.control_port}, token in {token_path}")
        if cfg.ports.tcp is not None:
            self.log(f"sim: vehicle i also serves tcp {cfg.ports.bind}:{cfg.ports.tcp}+10·i")
        personas = sorted({cfg.persona_of(i) for i in self.shard})
        self.log(
            f"sim: {len(self.shard)} vehicle(s) ({', '.join(personas)}); vehicle i binds udp "
            f"{cfg.ports.bind}:{cfg.ports.api_local}+i, sends to {cfg.ports.host}:"
            f"{cfg.ports.api_remote}+i"
            + (
                f" and {cfg.ports.host}:{cfg.ports.gcs_remote}"
                if cfg.ports.gcs_local is not None
                else ""
            )
        )

    async def _udp(
        self,
        loop: asyncio.AbstractEventLoop,
        v: SimVehicle,
        name: str,
        local: tuple[str, int],
        remote: tuple[str, int],
    ) -> MavlinkLink:
        rng = random.Random(self.cfg.seed * 7919 + v.index * 31 + len(v.links))
        link = MavlinkLink(
            v.index,
            name,
            v.autopilot,
            remote,
            self.tap,
            v.autopilot.faults.link,
            self.sim_time,
            rng,
            v.signing,
            self.outbox,
        )
        try:
            sock = bound_socket(local)
        except OSError as err:
            raise BindError("udp", local, f"vehicle {v.index} {name} link", err) from err
        transport, _ = await loop.create_datagram_endpoint(lambda: link, sock=sock)
        link.sock = sock  # the transport's; sent on directly
        self._transports.append(transport)
        v.links[name] = link
        return link

    async def _tcp(
        self, loop: asyncio.AbstractEventLoop, v: SimVehicle, local: tuple[str, int]
    ) -> None:
        ap = v.autopilot
        count = [0]
        live: set[str] = set()

        def register(client: TcpClientLink) -> str:
            """The new client's link name, or "" when :data:`MAX_TCP_CLIENTS` are served
            (each client's streams cost the whole fleet's step: a few hundred once put the
            simulator a minute behind real time)."""
            if len(live) >= MAX_TCP_CLIENTS:
                ap.counters["tcp_refused"] += 1
                return ""
            count[0] += 1
            name = f"tcp{count[0]}"
            # A TCP port is a SERIAL port, with the persona's rates for one.
            streams = telemetry.Streams(ap.persona.serial_stream_hz, self.cfg.physics_rate)
            ap.add_link(name, streams, client.send)
            live.add(name)
            return name

        def unregister(name: str) -> None:
            live.discard(name)
            ap.remove_link(name)

        def refused() -> None:
            ap.counters["tcp_accept_failed"] += 1
            if not self._shed_logged:
                self._shed_logged = True
                self.log(
                    f"sim: out of file descriptors (open-file limit {open_file_limit()}): a "
                    "TCP client that cannot have one is closed at once (tcp_accept_failed)"
                )

        def factory() -> TcpClientLink:
            return TcpClientLink(
                v.index, ap, self.tap, self.sim_time, register, unregister, v.signing
            )

        if self._spare is None:
            self._spare = Spare()
        try:
            server = Listener(loop, local, factory, self._spare, refused)
        except OSError as err:
            raise BindError("tcp", local, f"vehicle {v.index} TCP", err) from err
        self._servers.append(server)

    async def run(self, stop: asyncio.Event) -> None:
        """Step physics until ``stop`` is set."""
        wall_step = self.dt / self.cfg.speed
        next_wall = time.monotonic()
        stats, slept, start, cpu0 = self.step_stats, True, 0.0, 0.0
        while not stop.is_set():
            if stats is not None:
                start, cpu0 = time.monotonic(), stats.begin()
            self.step()
            next_wall += wall_step
            end = time.monotonic()
            delay = next_wall - end
            if stats is not None:
                stats.record(start, end, cpu0, next_wall - wall_step, slept, delay <= 0)
                slept = delay > 0
            if delay > 0:
                await _pause(next_wall, stop)
            else:
                self.overruns += 1
                if delay < -1.0:  # far behind: do not try to catch up a whole second
                    next_wall = time.monotonic()
                    self._fell_behind(-delay)
                await asyncio.sleep(0)

    def _fell_behind(self, seconds: float) -> None:
        """Count wall time the simulated clock lost; say so at 1 s, then every 10 s more.
        Autopilots never run slow: a flight flown meanwhile is not a real one."""
        self.behind_s += seconds
        if self.behind_s - self._warned_behind >= (10.0 if self._warned_behind else 1.0):
            self._warned_behind = self.behind_s
            if self.behind_hook is not None:
                self.behind_hook(self.behind_s, self.sim_time())
                return
            self.log(
                f"sim: running {self.behind_s:.1f} s behind real time at t = {self.sim_time():.1f}"
                " s (the host is too busy for this simulator)"
            )

    def step(self) -> None:
        """One physics step of every vehicle, plus scheduled faults; the step's UDP frames
        go out together at its end (:class:`sim_bridge.link.Outbox`)."""
        self.outbox.open = True
        try:
            self._step()
        finally:
            self.outbox.flush()

    def _step(self) -> None:
        self.ticks += 1
        now = self.sim_time()
        self._scheduled_faults(now)
        aps = [v.autopilot for v in self.vehicles]
        # The autopilots' own parts, called directly (what ``advance`` and ``send_due`` do).
        flights = [ap.flight for ap in aps]
        dt = self.dt
        for f in flights:
            f.advance(now, dt)
        self._geodetic(flights, now)
        for ap in aps:
            ap.mavlink.send_due(now)
        if self.all_ready_at is None and all(v.autopilot.ready for v in self.vehicles):
            self.all_ready_at = now
            self.log(f"sim: all {len(self.vehicles)} vehicle(s) ready at t = {now:.1f} s")

    def _geodetic(self, flights: list[Flight], now: float) -> None:
        """Every vehicle's reported position in WGS-84, in one vectorised conversion."""
        ned = np.array([f.reported_pos() for f in flights])
        if self._origins is None:
            self._origins = np.array(
                [[f.home.lat_deg, f.home.lon_deg, f.home.alt_m] for f in flights]
            )
        lat, lon, alt = ned_to_geodetic_many(ned, self._origins)
        # Python floats (``tolist``): the values of ``float(lat[i])``, without numpy's indexing.
        for f, la, lo, al in zip(flights, lat.tolist(), lon.tolist(), alt.tolist(), strict=True):
            f.set_geodetic(la, lo, al, now)

    def _scheduled_faults(self, now: float) -> None:
        for s in self._faults.due(now):
            self.inject(s.vehicle, s.kind, s.on, s.value)

    def inject(self, vehicle: int, kind: str, on: bool, value: float | None = None) -> None:
        """Switch a fault of global vehicle index ``vehicle`` on or off (at run time, from
        tests or the control port); ValueError if this fleet does not host it."""
        if vehicle not in self.shard:
            raise ValueError(f"vehicle {vehicle} does not exist")
        ap = self.vehicles[vehicle - self.shard.start].autopilot
        apply_fault(ap, kind, on, value, self.sim_time())
        self.log(f"sim: vehicle {vehicle}: fault {kind} {'on' if on else 'off'}")

    def status(self) -> dict[str, Any]:
        return {
            "t": self.sim_time(), "ready": [v.autopilot.ready for v in self.vehicles],
            "armed": [v.autopilot.armed for v in self.vehicles],
            "mode": [v.autopilot.mode.value for v in self.vehicles],
            "overruns": self.overruns, "ticks": self.ticks, "behind_s": self.behind_s,
        }  # fmt: skip

    async def close(self) -> None:
        for t in self._transports:
            t.close()
        for s in self._servers:
            s.close()
            await s.wait_closed()
        self._transports.clear()
        if self._spare is not None:
            self._spare.release()
        await asyncio.sleep(0)
        self.tap.close()
        if self.control is not None:
            self.control.close()


STOP_POLL = 0.1  # s: a slow simulation (speed < 1) still sees a stop this soon


async def _pause(until: float, stop: asyncio.Event) -> None:
    """Sleep until monotonic time ``until``, or until ``stop`` (seen within
    :data:`STOP_POLL`): a plain sleep, cheaper than ``wait_for(stop.wait())``, which
    makes a task each step."""
    while (left := until - time.monotonic()) > 0 and not stop.is_set():
        await asyncio.sleep(min(left, STOP_POLL))


class _ControlProtocol(asyncio.DatagramProtocol):
    """``{"vehicle": 2, "fault": "gps_loss", "on": true}`` or ``{"status": true}`` as JSON,
    each with the run's ``"token"`` (:mod:`sim_bridge.control`)."""

    def __init__(self, fleet: Fleet, guard: ControlGuard) -> None:
        self.fleet, self.guard = fleet, guard
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        req = self.guard.admit(data, addr)
        if isinstance(req, str):
            reply: dict[str, Any] = {"ok": False, "error": req}
        else:
            try:
                reply = control_request(self.fleet, req)
            except Exception as exc:  # a bad request is answered, never fatal
                reply = {"ok": False, "error": str(exc)}
            if req.get("status") and reply.get("ok"):
                reply["control_refused"] = self.guard.refused
        if self.transport is not None:
            self.transport.sendto(json.dumps(reply).encode(), addr)


def control_request(fleet: Fleet, req: Any) -> dict[str, Any]:
    """Answer one control request (see :class:`_ControlProtocol`); bad input is answered."""
    try:
        if req.get("status"):
            return {"ok": True, **fleet.status()}
        targets = fleet.shard if req["vehicle"] == "all" else [int(req["vehicle"])]
        for i in targets:
            fleet.inject(i, str(req["fault"]), bool(req.get("on", True)), req.get("value"))
        return {"ok": True}
    except Exception as exc:
        return {"ok": False, "error": str(exc)}


class FleetThread:
    """Run a fleet on its own event loop in a background thread (for tests and tools)."""

    def __init__(self, cfg: FleetConfig, log: Callable[[str], None] = lambda s: None) -> None:
        self.fleet = Fleet(cfg, log)
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._main, name="sim-fleet", daemon=True)
        self._started = threading.Event()
        self._error: BaseException | None = None

    def _main(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._body())
        except BaseException as exc:  # surfaced to the caller of start()
            self._error = exc
            self._started.set()
        finally:
            self._loop.close()

    async def _body(self) -> None:
        self._stop = asyncio.Event()
        await self.fleet.start()
        self._started.set()
        try:
            await self.fleet.run(self._stop)
        finally:
            await self.fleet.close()

    def __enter__(self) -> FleetThread:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self, timeout: float = 30.0) -> FleetThread:
        self._thread.start()
        if not self._started.wait(timeout):
            raise TimeoutError("fleet did not start")
        if self._error is not None:
            raise self._error
        return self

    def call(self, func: Callable[[], Any], timeout: float = 5.0) -> Any:
        """Run ``func`` on the fleet's loop (thread-safe) and return its result."""

        async def wrapper() -> Any:
            return func()

        return asyncio.run_coroutine_threadsafe(wrapper(), self._loop).result(timeout)

    def wait_until(self, pred: Callable[[Fleet], bool], timeout: float) -> bool:
        """Poll ``pred`` on the fleet's loop until it holds or ``timeout`` (wall s) passes."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.call(lambda: pred(self.fleet)):
                return True
            time.sleep(0.05)
        return False

    def stop(self, timeout: float = 10.0) -> None:
        if self._stop is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout)
