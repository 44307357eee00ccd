"""The companion daemon: one timed loop per vehicle, gluing link, bus, law and safety.

Each tick (default 20 Hz, monotonic clock): drain the autopilot link and the bus; update
the neighbour table; step the mission state machine; in a flying state run the law, the
progress rule and the safety filter and send the setpoint; publish our state; log the
tick. No maths lives here: it is all in ``companion.law``, ``companion.mission``,
``companion.safety``.
"""

from __future__ import annotations

import json
import logging
import math
import random
import select
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import IO

import numpy as np

from companion.autopilot import make_autopilot
from companion.autopilot.interface import CommandResult, LandedState, Request
from companion.bus import codec
from companion.bus.codec import PayloadError, StateMsg
from companion.bus.zenoh_bus import SwarmBus
from companion.config import CompanionConfig
from companion.law import Egos, LawState, RingTarget, distributed_step
from companion.law.distributed import compile_law
from companion.mission.progress import Phase, ProgressInputs, advance_progress
from companion.mission.states import Command, Inputs, State, next_state
from companion.neighbours import NeighbourTable
from companion.safety import Action, OwnState, SafetyFilter
from swarm_common.geodesy import GeoPoint, geodetic_to_ned

log = logging.getLogger("companion")

_FLYING = {State.CLIMB, State.FORM, State.TRANSIT, State.ARRIVED}
_RETRY_AFTER = 1.0  # s before a refused command is tried again
SURPRISE_M = 0.25  # a pose this far from its published prediction is published at once
SURPRISE_MPS = 0.5
_M_PER_DEG = 111_319.49  # metres per degree of latitude (WGS-84 equatorial radius)


class Companion:
    """One vehicle's daemon. ``run(stop)`` until the event is set, then leave it holding."""

    def __init__(
        self, cfg: CompanionConfig, vehicle: int, clock: Callable[[], float] = time.monotonic
    ):
        self.cfg = cfg
        self.vehicle = vehicle
        self.clock = clock
        self.dt = 1.0 / cfg.rate_hz
        self.driver = make_autopilot(cfg.autopilot, clock)
        self.bus = SwarmBus(cfg.zenoh, cfg.swarm, vehicle)
        self.table = NeighbourTable(vehicle, cfg.stale_after, clock)
        self.safety = SafetyFilter(cfg.safety)
        self.origin = GeoPoint(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt)
        self.path = cfg.mission.path.build()
        self.state = State.CONNECT
        self.reason = "starting"
        self.law_state = LawState.initial(1)
        self.phase, self.s, self.centre_speed = int(Phase.FORM), 0.0, 0.0
        self.boot = random.getrandbits(32)
        self.seq = 0
        self.counters: Counter[str] = Counter()
        self.command: Command | None = None
        self.last_command: str | None = None
        self.last_command_id: str | None = None  # echoed in the status: the acknowledgement
        self.alive: set[int] = set()
        self._sent_at: dict[Request, float] = {}
        self._entered_at = clock()
        self._safety_hold = False
        self._formed = False
        self._next_status = 0.0
        self._key_ids: dict[str, int | None] = {}
        self._last_published: tuple[float, float, float, float, float] | None = None
        self.overruns = 0
        self.ticks = 0
        compile_law(cfg.law, self.dt)  # the first flying tick must not wait for it
        path = (cfg.tick_log or "").replace("{id}", str(vehicle))
        self._tick_log: IO[str] | None = open(path, "a", encoding="utf-8") if path else None  # noqa: SIM115

    # ----------------------------------------------------------------------- loop
    def run(self, stop: threading.Event) -> None:
        next_tick = self.clock()
        errors = 0
        try:
            while not stop.is_set():
                try:
                    self.tick()
                    errors = 0
                except Exception:  # never die in flight: stop, and hold if it persists
                    errors += 1
                    self.counters["tick_error"] += 1
                    log.exception("vehicle %d: tick failed (%d in a row)", self.vehicle, errors)
                    self._contain(errors)
                self.ticks += 1
                next_tick += self.dt
                delay = next_tick - self.clock()
                if delay > 0:
                    self._between_ticks(next_tick, stop)
                else:
                    self.overruns += 1
                    if delay < -1.0:
                        next_tick = self.clock()
        finally:
            self.shutdown()

    def _between_ticks(self, deadline: float, stop: threading.Event) -> None:
        """Wait for the next tick on the autopilot link: a pose that departs from what was
        last published (beyond what its velocity predicts) is published at once, so the
        neighbours hear a surprise without waiting for this vehicle's next tick."""
        fd = self.driver.fileno()
        while not stop.is_set():
            left = deadline - self.clock()
            if left <= 0:
                return
            if fd is None:  # MAVSDK owns its sockets: just wait
                stop.wait(left)
                return
            try:
                readable, _, _ = select.select([fd], [], [], min(left, 0.1))
            except (OSError, ValueError):  # the link was closed under us: the tick reopens
                stop.wait(left)
                return
            if not readable:
                continue
            try:
                seen = self.driver.telemetry.received
                self.driver.poll()
                if self.driver.telemetry.received == seen:  # no new position
                    continue
                now = self.clock()
                if self._surprised(now):
                    own = self._own_state(now)
                    self.counters["early_publish"] += 1
                    self._publish(own, now)
            except Exception:  # the tick will meet it again, and contain it
                self.counters["between_ticks_error"] += 1
                return

    def _surprised(self, now: float) -> bool:
        """The newest telemetry departs from the last published state's prediction. A flat
        approximation on raw latitude and longitude suffices for this decision (it runs at
        the telemetry rate); what is published is converted exactly."""
        t = self.driver.telemetry
        if self._last_published is None or not math.isfinite(t.lat + t.vel[0] + t.vel[1]):
            return False
        at, lat, lon, vn, ve = self._last_published
        dt = now - at
        dn = (t.lat - lat) * _M_PER_DEG - vn * dt
        de = (t.lon - lon) * _M_PER_DEG * math.cos(math.radians(lat)) - ve * dt
        return (
            math.hypot(dn, de) > SURPRISE_M
            or math.hypot(t.vel[0] - vn, t.vel[1] - ve) > SURPRISE_MPS
        )

    def _contain(self, errors: int) -> None:
        """After a failed tick: zero velocity; after three in a row, the autopilot's hold."""
        try:
            if self.state in _FLYING and self.driver.connected:
                if errors >= 3:
                    self.state, self.reason = State.HOLD, "internal error"
                    self.driver.request(Request.HOLD)
                else:
                    self.driver.send_velocity(0.0, 0.0, 0.0)
        except Exception:
            log.exception("vehicle %d: could not contain the error", self.vehicle)

    def shutdown(self) -> None:
        """Leave the vehicle holding, never flying on its last setpoint; close everything."""
        try:
            if self.state in _FLYING and self.driver.connected:
                self.driver.request(Request.HOLD)
                deadline = self.clock() + 1.5
                while self.driver.pending(Request.HOLD) and self.clock() < deadline:
                    self.driver.poll()
                    time.sleep(0.02)
                log.info(
                    "vehicle %d: shutdown: hold %s",
                    self.vehicle,
                    self.driver.result(Request.HOLD),
                )
        finally:
            self.bus.close()
            self.driver.close()
            if self._tick_log is not None:
                self._tick_log.close()

    def tick(self) -> None:
        now = self.clock()
        self.driver.poll()
        self._read_bus()
        own = self._own_state(now)
        self._step_state(own)
        cmd_law: list[float] | None = None
        out: list[float] | None = None
        action = None
        reasons: list[str] = []
        used: list[int] = []
        if self.state in _FLYING and own is not None and self.driver.connected:
            cmd_law, out, action, reasons, used = self._fly(own, now)
        self._publish(own, now)
        if self._tick_log is not None:
            self._tick_log.write(
                json.dumps(
                    {
                        "t": round(now, 4),
                        "dur_ms": round((self.clock() - now) * 1000.0, 3),
                        "published_early": self.counters["early_publish"],
                        "state": self.state.value,
                        "phase": self.phase,
                        "s": round(self.s, 3),
                        "centre_speed": round(self.centre_speed, 3),
                        "own": None
                        if own is None
                        else [round(float(x), 3) for x in (*own.pos, *own.vel)],
                        "neighbours": used,
                        "cmd_law": cmd_law,
                        "cmd_out": out,
                        "action": action.value if action else None,
                        "reasons": reasons,
                    }
                )
                + "\n"
            )

    # --------------------------------------------------------------------- inputs
    def _read_bus(self) -> None:
        states, commands, alive, left = self.bus.take()
        self.alive = alive
        for vid in left:
            self.table.remove(vid)
        if len(self._key_ids) > 4096:  # bounded: made-up keys cannot grow it without limit
            self._key_ids.clear()
        for key, payload in states.items():
            key_vehicle = self._key_ids.get(key, -1)
            if key_vehicle == -1:
                key_vehicle = self._key_ids[key] = codec.vehicle_from_key(key)
            if key_vehicle is None:
                self.counters["reject_key"] += 1
                continue
            if key_vehicle == self.vehicle:
                continue
            try:
                msg = codec.decode(payload, key_vehicle)
            except PayloadError as err:
                self.counters[f"reject_{err.reason}"] += 1
                continue
            if not self.table.update(msg):
                self.counters["reject_replayed"] += 1
        for raw in commands:
            try:
                req = json.loads(raw.decode())
                self.command = Command(req["cmd"])
                self.last_command = req["cmd"]
                self.last_command_id = str(req.get("id", ""))[:64]
            except (ValueError, KeyError, TypeError, UnicodeDecodeError, AttributeError):
                self.counters["reject_command"] += 1

    def _own_state(self, now: float) -> OwnState | None:
        t = self.driver.telemetry
        if not math.isfinite(t.lat):
            return None
        n, e, d = geodetic_to_ned(t.lat, t.lon, t.alt, self.origin)
        return OwnState(np.array([n, e, d]), np.array(t.vel, dtype=float), now - t.received)

    def _step_state(self, own: OwnState | None) -> None:
        d = self.driver
        t = d.telemetry
        alt = -float(own.pos[2]) if own is not None else 0.0
        in_air = (
            t.landed in (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING) or alt > 1.0
        )
        left_offboard = (
            self.state in (State.FORM, State.TRANSIT)
            and not t.in_offboard
            and self.clock() - self._entered_at > 2.0
        )
        inputs = Inputs(
            link_up=d.connected, autopilot_ready=t.ready, armed=t.armed, in_air=in_air,
            altitude_reached=abs(alt - self.cfg.formation_altitude) < 0.5,
            formed=self.phase >= Phase.TRANSIT, arrived=self.phase >= Phase.ARRIVED,
            safety_hold=self._safety_hold, autopilot_took_over=left_offboard, command=self.command,
            auto_start=self.cfg.auto_start, land_on_arrival=self.cfg.on_arrival == "land",
        )  # fmt: skip
        self.command = None
        new, why = next_state(self.state, inputs)
        if new is not self.state:
            log.info("vehicle %d: %s → %s (%s)", self.vehicle, self.state.value, new.value, why)
            self.state, self.reason, self._entered_at = new, why or "", self.clock()
            self._safety_hold = False
            self._on_enter(new)

    def _on_enter(self, state: State) -> None:
        d = self.driver
        if state is State.HOLD:
            d.request(Request.HOLD)
        elif state is State.LAND:
            d.request(Request.LAND)
        elif state is State.RETURN:
            d.request(Request.RETURN)
        elif state is State.CONNECT:
            d.open()  # reconnect

    def _try(self, what: Request, value: float = math.nan) -> None:
        """Request ``what`` unless it is waiting for its answer or was refused just now."""
        d = self.driver
        if d.pending(what) or self.clock() - self._sent_at.get(what, -math.inf) < _RETRY_AFTER:
            return
        result = d.result(what)
        if result not in (None, CommandResult.ACCEPTED):
            log.warning(
                "vehicle %d: %s refused (%s), retrying", self.vehicle, what.value, result.value
            )
            self.counters[f"refused_{what.value}_{result.value}"] += 1
        self._sent_at[what] = self.clock()
        d.request(what, value)

    # -------------------------------------------------------------------- flying
    def _fly(
        self, own: OwnState, now: float
    ) -> tuple[list[float], list[float], Action, list[str], list[int]]:
        d = self.driver
        alt_err = self.cfg.formation_altitude + float(own.pos[2])  # > 0: below the target
        vd = float(np.clip(-0.8 * alt_err, -self.cfg.climb_speed, self.cfg.climb_speed))
        if self.state is State.CLIMB:
            cmd = np.array([0.0, 0.0, vd])
            step = d.profile.entry_step(d.telemetry)
            if step.stream:
                d.send_velocity(0.0, 0.0, vd)
            if step.request is not None:
                self._try(step.request, self.cfg.formation_altitude)
            out_climb = cmd.tolist() if step.stream else [0.0, 0.0, 0.0]
            return cmd.tolist(), out_climb, Action.FLY, [step.label], []

        # Presence (liveliness) is the authority on who is in the swarm: a well-formed state
        # from a vehicle that holds no token is not used.
        nbrs, entries = self.table.law_view(self.cfg.extrapolate, only=self.alive - {self.vehicle})
        n_live = len(self.alive - {self.vehicle}) + 1
        centre = self.path.point(np.array([self.s]))
        centre_vel = self.path.tangent(np.array([self.s])) * self.centre_speed
        out = distributed_step(
            Egos(
                own.pos[None, :2], self.safety.base_velocity(own.vel, now, self.dt)[None, :],
                np.array([self.vehicle]),
            ),
            nbrs, RingTarget(centre, centre_vel, np.array([n_live])), self.law_state, self.cfg.law,
            self.dt,
        )  # fmt: skip
        self.law_state = out.state
        ids = [e.msg.vehicle for e in entries]
        index = {v: i for i, v in enumerate(ids)}
        phase, s, speed = advance_progress(
            ProgressInputs(
                phase=np.array([self.phase]),
                s=np.array([self.s]),
                speed=np.array([self.centre_speed]),
                formed=out.state.formed,
                nbr_phase=np.array([[e.msg.phase for e in entries]], dtype=np.int64).reshape(1, -1),
                nbr_s=np.array([[e.msg.s for e in entries]], dtype=float).reshape(1, -1),
                nbr_speed=np.array([[e.msg.speed for e in entries]], dtype=float).reshape(1, -1),
                nbr_age=np.array([[now - e.received for e in entries]], dtype=float).reshape(1, -1),
                nbr_formed=np.array([[e.msg.formed for e in entries]], dtype=bool).reshape(1, -1),
                nbr_valid=np.ones((1, len(entries)), dtype=bool),
                pred=np.array([index.get(int(out.pred_id[0]), -1)]),
                succ=np.array([index.get(int(out.succ_id[0]), -1)]),
            ),
            self.cfg.mission.transit_speed,
            self.cfg.mission.transit_accel,
            self.dt,
            self.path.length,
        )
        self.phase, self.s, self.centre_speed = int(phase[0]), float(s[0]), float(speed[0])
        self._formed = bool(out.state.formed[0])
        cmd = np.array([out.velocity[0, 0], out.velocity[0, 1], vd])
        offsets = np.array(
            [[e.msg.pos[0] - own.pos[0], e.msg.pos[1] - own.pos[1], 0.0] for e in entries]
        ).reshape(-1, 3)
        ages = np.asarray(nbrs.age).reshape(-1) if nbrs.age is not None else np.zeros(len(entries))
        res = self.safety.filter(cmd, own, offsets, ages, n_live > 1, now, self.dt)
        if res.action is Action.HOLD:
            self._safety_hold = True
        else:
            d.send_velocity(*res.velocity.tolist())
        return cmd.tolist(), res.velocity.tolist(), res.action, res.reasons, ids

    # ---------------------------------------------------------------- publishing
    def _publish(self, own: OwnState | None, now: float) -> None:
        if own is not None and np.isfinite(own.pos).all() and np.isfinite(own.vel).all():
            t = self.driver.telemetry
            flags = (
                (codec.FORMED if self._formed else 0)
                | (codec.ARMED if t.armed else 0)
                | (codec.OFFBOARD if t.in_offboard else 0)
            )
            self.seq = (self.seq + 1) & 0xFFFFFFFF
            msg = StateMsg(
                self.vehicle,
                self.boot,
                self.seq,
                now,
                tuple(own.pos.tolist()),
                tuple(own.vel.tolist()),
                max(self.s, 0.0),
                self.centre_speed,
                int(self.path.waypoint_index(np.array(self.s))),
                self.phase,
                flags,
            )
            try:
                self.bus.publish_state(codec.encode(msg))
                tel = self.driver.telemetry
                self._last_published = (now, tel.lat, tel.lon, tel.vel[0], tel.vel[1])
            except Exception:  # a value the wire format cannot carry: skip, never crash
                self.counters["publish_error"] += 1
        if now >= self._next_status:
            self._next_status = now + 0.5
            self.bus.publish_status({
                "vehicle": self.vehicle, "state": self.state.value, "reason": self.reason,
                "phase": self.phase, "s": round(self.s, 2), "formed": self._formed,
                "neighbours": len(self.table.fresh()), "last_command": self.last_command,
                "last_command_id": self.last_command_id,
                "rejects": {k: v for k, v in self.counters.items() if k.startswith("reject")},
                "overruns": self.overruns, "ticks": self.ticks,
            })  # fmt: skip
