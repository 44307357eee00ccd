"""Session 12's cheaper tick forms give what the forms they replace gave, bit for bit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from companion.bus.codec import FORMED, IN_RING, LeadInfo, StateMsg
from companion.flight import _heard_lead, _heard_slot, heard_from
from companion.law.separation import separation_guard
from companion.law.speed import clamp_speed, limit_acceleration
from companion.mission.progress import Phase
from companion.mission.vehicle_step import Heard
from companion.neighbours import Entry, NeighbourTable, _replay, trim
from companion.plausibility import Held, check
from companion.safety import (
    Action,
    Geofence,
    Obstacles,
    OwnState,
    SafetyConfig,
    SafetyFilter,
    SafetyResult,
    untrusted_because,
)
from tests.unit.companion_fakes import FakeClock


def _heard_from_before(entries: list[Entry], now: float) -> Heard:
    """heard_from as it was until session 11 (tuples of rows, then fields picked)."""
    k = len(entries)
    msgs = [e.msg for e in entries]
    rows = np.array(
        [(*e.msg.pos[:2], *e.msg.vel[:2], e.received, e.msg.s, e.msg.speed) for e in entries],
        dtype=np.float64,
    ).reshape(1, k, 7)
    ints = np.array([(m.vehicle, m.phase) for m in msgs], dtype=np.int64).reshape(1, k, 2)
    return Heard(
        pos=rows[..., 0:2].copy(), vel=rows[..., 2:4].copy(), ids=ints[..., 0].copy(),
        valid=np.ones((1, k), dtype=bool), age=np.maximum(0.0, now - rows[..., 4]),
        phase=ints[..., 1].copy(), s=rows[..., 5].copy(), speed=rows[..., 6].copy(),
        formed=np.array([m.formed for m in msgs], dtype=bool).reshape(1, k),
        lead=_heard_lead(entries), slot=_heard_slot(msgs),
    )  # fmt: skip


def _same(a: object, b: object) -> None:
    """Equal field by field: the same dtypes, shapes and bits (NaN where NaN)."""
    if a is None or b is None:
        assert a is b
        return
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
        return
    assert type(a) is type(b) and dataclasses.is_dataclass(a)
    for f in dataclasses.fields(a):  # type: ignore[arg-type]
        _same(getattr(a, f.name), getattr(b, f.name))


def _random_entry(rng: np.random.Generator, v: int, extras: str) -> Entry:
    def f() -> float:
        return float(rng.choice([rng.normal(0, 300), 0.0, -0.0, rng.uniform(0, 1e-300)]))

    lead = slot = None
    if extras == "lead" and rng.random() < 0.7:
        lead = LeadInfo((f(), f()), (f(), f()), int(rng.integers(-1, 30)),
                        int(rng.integers(0, 256)), bool(rng.random() < 0.5), abs(f()))  # fmt: skip
    if extras == "slot" and rng.random() < 0.7:
        slot = float(rng.uniform(-math.pi, math.pi))
    flags = int(rng.integers(0, 32)) | (FORMED if rng.random() < 0.5 else 0) | IN_RING
    msg = StateMsg(v, 1, int(rng.integers(0, 2**32)), f(), (f(), f(), f()), (f(), f(), f()),
                   abs(f()), abs(f()), 0, int(rng.integers(0, 3)), flags, lead, slot)  # fmt: skip
    return Entry(msg, float(rng.uniform(0, 200)))


def test_heard_from_in_one_flat_list_equals_the_rows_it_replaced() -> None:
    rng = np.random.default_rng(12)
    for case in range(600):
        extras = ("none", "lead", "slot")[case % 3]
        k = int(rng.integers(0, 30))
        ids = rng.choice(np.arange(1, 65535), size=k, replace=False)
        entries = [_random_entry(rng, int(v), extras) for v in ids]
        now = float(rng.uniform(0, 250))
        _same(heard_from(entries, now), _heard_from_before(entries, now))


def _stale_margins_before(ages: np.ndarray, a_max: float, v_max: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        grown = np.minimum(2.0 * v_max, a_max * ages) * ages
    return np.where(ages > 0.0, grown, 0.0)


class _FilterBefore(SafetyFilter):
    """The safety filter as it was until session 11: numpy margins, three kernel calls."""

    def filter(  # type: ignore[override]
        self, command: np.ndarray, own: OwnState, neighbour_offsets: np.ndarray,
        neighbour_ages: np.ndarray, expect_neighbours: bool, now: float, dt: float,
        obstacles: Obstacles | None = None, extra_margin: float = 0.0,
    ) -> SafetyResult:  # fmt: skip
        cfg = self.cfg
        base = self.base_velocity(own.vel, now, dt)
        reasons: list[str] = []
        v = np.asarray(command, dtype=float).copy()
        if not np.isfinite(v).all():
            v[:] = 0.0
            reasons.append("non-finite command")
        untrusted = untrusted_because(cfg, own, len(neighbour_offsets), expect_neighbours)
        if untrusted:
            since = self._untrusted_since if self._untrusted_since is not None else now
            self._untrusted_since = since
            if now - since >= cfg.hold_after:
                return self._out(
                    now, SafetyResult(np.zeros(3), Action.HOLD, [*untrusted, "holding"])
                )
            return self._out(now, SafetyResult(np.zeros(3), Action.STOP, untrusted))
        self._untrusted_since = None
        v = self._geofence(v, own, reasons)
        reach = cfg.safety_distance + max(extra_margin, 0.0)
        margins = reach + _stale_margins_before(
            np.asarray(neighbour_ages, dtype=float), cfg.max_accel, cfg.max_speed_xy
        )
        offsets = np.asarray(neighbour_offsets, dtype=float).reshape(-1, 3)[:, :2]
        if obstacles is not None and len(obstacles.offsets):
            offsets = np.concatenate([offsets, obstacles.offsets])
            margins = np.concatenate([margins, reach + obstacles.margins])
        if len(offsets):
            offsets = np.ascontiguousarray(offsets, dtype=float)
            gx, gy, changed = separation_guard(
                float(v[0]), float(v[1]), offsets, margins, cfg.max_accel, dt, cfg.max_speed_xy,
                cfg.response_lag, min(max(own.age, 0.0), cfg.own_stale_after),
            )  # fmt: skip
            if changed:
                v[0], v[1] = gx, gy
                reasons.append("separation")
        vx, vy = limit_acceleration(
            float(v[0]), float(v[1]), float(base[0]), float(base[1]), cfg.max_accel, dt
        )
        vx, vy = clamp_speed(vx, vy, cfg.max_speed_xy)
        vz = min(max(float(v[2]), -cfg.max_climb), cfg.max_descent)
        if (vx, vy, vz) != (v[0], v[1], v[2]) and "caps" not in reasons:
            reasons.append("caps")
        return self._out(now, SafetyResult(np.array([vx, vy, vz]), Action.FLY, reasons))


def test_the_compiled_guard_and_caps_equal_the_numpy_form_they_replaced() -> None:
    rng = np.random.default_rng(21)
    configs = [
        SafetyConfig(),
        SafetyConfig(safety_distance=1.0, max_accel=1.5, max_speed_xy=3.0, response_lag=0.0),
        SafetyConfig(geofence=Geofence(centre=(0.0, 0.0), radius=40.0)),
    ]
    guarded = 0
    for case in range(300):
        cfg = configs[case % len(configs)]
        new, old = SafetyFilter(cfg), _FilterBefore(cfg)
        now = 100.0
        for _ in range(8):
            now += float(rng.choice([0.05, 0.02, 0.3]))
            dt = float(rng.choice([0.05, 0.02, 0.1]))
            k, m = int(rng.integers(0, 8)), int(rng.integers(0, 4))
            offsets = np.zeros((k, 3))
            offsets[:, :2] = rng.normal(0, 4, size=(k, 2))
            ages = rng.choice(
                np.array([0.0, -0.1, 0.05, 0.4, 2.0, 5.0, 9.0, np.inf, np.nan]), size=k
            )
            obstacles = Obstacles(rng.normal(0, 5, size=(m, 2)), rng.uniform(-1, 2, size=m))
            own = OwnState(
                np.array([*rng.normal(0, 30, 2), -rng.uniform(0, 20)]), rng.normal(0, 2, 3),
                float(rng.choice([0.0, 0.1, 0.6])), float(rng.choice([0.0, 2.0])),
            )  # fmt: skip
            cmd = rng.normal(0, 4, 3)
            if rng.random() < 0.05:
                cmd[int(rng.integers(0, 3))] = np.nan
            args = (cmd, own, offsets, ages, bool(rng.random() < 0.3), now, dt)
            obs = None if rng.random() < 0.3 else obstacles
            extra = float(rng.choice([0.0, 0.5, -1.0]))
            got = new.filter(*args, obstacles=obs, extra_margin=extra)
            want = old.filter(*args, obstacles=obs, extra_margin=extra)
            assert got.velocity.tobytes() == want.velocity.tobytes(), (case, got, want)
            assert (got.action, got.reasons) == (want.action, want.reasons)
            guarded += "separation" in want.reasons
    assert guarded > 100  # the guard acted often enough to be tested


def test_entering_with_the_distance_inlined_equals_near_per_neighbour() -> None:
    from companion.urgency import _near, entering

    rng = np.random.default_rng(8)
    hits = 0
    for _ in range(2000):
        own = tuple(rng.choice([rng.normal(0, 3), np.nan]) if rng.random() < 0.05
                    else rng.normal(0, 3) for _ in range(3))  # fmt: skip
        around = [
            (int(v), tuple(rng.normal(0, 4, 3).tolist())) for v in range(int(rng.integers(0, 8)))
        ]
        before = frozenset(int(v) for v in rng.choice(8, size=int(rng.integers(0, 4))))
        d, dz = float(rng.choice([1.0, 3.0, 6.0])), float(rng.choice([0.5, 2.0, 5.0]))
        want = frozenset(v for v, pos in around if _near(pos, own, d, dz))  # type: ignore[arg-type]
        got = entering(own, iter(around), before, d, dz)  # type: ignore[arg-type]
        assert got == (want, not want <= before)
        hits += bool(want)
    assert hits > 200
    on_edges = [(1, (0.0, 0.0, -8.0)), (2, (3.0, 0.0, -10.0)), (3, (1.0, 0.0, -10.0))]
    want = frozenset(v for v, pos in on_edges if _near(pos, (0.0, 0.0, -10.0), 3.0, 2.0))
    assert want == {3}
    assert entering((0.0, 0.0, -10.0), on_edges, frozenset(), 3.0, 2.0) == (want, True)


class _TableBefore(NeighbourTable):
    """The neighbour table's admission as it was until session 11 (BootOrder's two calls)."""

    def _admit(self, msg: StateMsg, now: float) -> str | None:
        vid = msg.vehicle
        counters = self.counters
        if vid == self.own_id:
            counters["own_echo"] += 1
            return "own_echo"
        boots = self.boots
        old_boot = boots.refusal(vid, msg.boot, now)
        if old_boot is not None:
            counters[old_boot] += 1
            return old_boot
        raw = self._raw.get(vid) if vid in self._latest else None
        kept = msg
        if self.limits is not None:
            verdict = check(msg, raw, now, self.limits)
            if verdict.refused is not None:
                counters[verdict.refused] += 1
                return verdict.refused
            if verdict.distrusted is not None:
                counters[f"distrusted_{verdict.distrusted}"] += 1
                kept = msg._replace(phase=int(Phase.FORM), s=0.0, speed=0.0,
                                    flags=msg.flags & ~FORMED)  # fmt: skip
        else:
            refused = _replay(msg, raw)
            if refused is not None:
                counters[refused] += 1
                return refused
        if boots.heard(vid, msg.boot, now):
            counters["restarted"] += 1
        self._raw[vid] = Held(msg, now)
        self._latest[vid] = Entry(kept, now)
        if msg.flags & IN_RING:
            self._out_since.pop(vid, None)
        else:
            self._out_since.setdefault(vid, now)
            trim(self._out_since, self._latest)
        if self.ghosts.discard(vid):
            counters["ghost_heard_again"] += 1
        counters["accepted"] += 1
        return None


def test_admission_with_the_current_boot_read_once_equals_the_two_calls() -> None:
    from companion.mission.path import line_path
    from companion.plausibility import Limits

    rng = np.random.default_rng(5)
    path = line_path((0.0, 0.0), (300.0, 0.0), 10.0)
    for case in range(40):
        limits = None if case % 4 == 0 else Limits(v_max=4.0, vehicle_speed=10.0,
                                                   transit_speed=1.0, radius=15.0, path=path,
                                                   area_margin=50.0)  # fmt: skip
        clock = FakeClock(100.0)
        new = NeighbourTable(0, 1.0, clock, limits)
        new.twins.declared = lambda vehicle, boot: False  # type: ignore[method-assign]
        # (a twin outliving the boot believed is reinstated: new behaviour, test_twins.py)
        old = _TableBefore(0, 1.0, clock, limits)
        seq = {v: 0 for v in range(6)}
        for _ in range(150):
            clock.t += float(rng.choice([0.05, 0.05, 0.4, 6.0]))
            batch = []
            for _ in range(int(rng.integers(0, 6))):
                v = int(rng.integers(0, 6))
                seq[v] += int(rng.choice([1, 1, 1, 0, -1, 5000]))
                boot = int(rng.choice([7, 7, 7, 6, 8]))
                pos = (float(rng.normal(0, 20)), float(rng.normal(0, 20)), -8.0)
                vel = (float(rng.normal(0, 3)), float(rng.normal(0, 3)), 0.0)
                flags = int(rng.choice([IN_RING | FORMED, IN_RING, 0]))
                batch.append(StateMsg(v, boot, seq[v] % 2**32, clock.t, pos, vel,
                                      float(rng.uniform(0, 40)), float(rng.uniform(0, 2)), 0,
                                      int(rng.integers(0, 3)), flags))  # fmt: skip
            # A refused boot still speaking is now named a second daemon (companion.twins)
            # where it was an old boot: the same refusal under another name.
            got = ["old_boot" if why == "twin" else why for why in new.admit_all(batch)]
            assert got == old.admit_all(batch)
            if rng.random() < 0.05:
                gone = int(rng.integers(1, 6))
                new.remove(gone)
                old.remove(gone)
            assert new.fresh() == old.fresh()
            counted = {k: n for k, n in new.counters.items() if k != "missed"}  # counted since
            if "twin" in counted:
                counted["old_boot"] = counted.get("old_boot", 0) + counted.pop("twin")
            assert counted == old.counters
            assert new.boots.current == old.boots.current
            assert [g.msg for g in new.ghosts] == [g.msg for g in old.ghosts]


def test_the_tick_records_own_state_is_rounded_as_before() -> None:
    from companion.daemon import _rounded

    rng = np.random.default_rng(4)
    for _ in range(3000):
        pos, vel = rng.normal(0, 10.0 ** rng.integers(-3, 5), 3), rng.normal(0, 3, 3)
        if rng.random() < 0.05:
            pos[int(rng.integers(0, 3))] = rng.choice([np.nan, np.inf, -0.0, 2.0005, -1.0015])
        own = OwnState(pos, vel, 0.0)
        want = [round(float(x), 3) for x in (*own.pos, *own.vel)]
        got = _rounded(own)
        assert [math.copysign(1, x) for x in got] == [math.copysign(1, x) for x in want]
        assert np.array_equal(got, want, equal_nan=True)


def test_out_of_ring_at_one_clock_reading_is_in_ring_per_vehicle() -> None:
    rng = np.random.default_rng(9)
    for _ in range(200):
        clock = FakeClock(100.0)
        table = NeighbourTable(0, 1e9, clock)
        for _ in range(int(rng.integers(1, 60))):
            clock.t += float(rng.choice([0.0, 0.05, 0.5, 1.0, 2.0]))
            v = int(rng.integers(1, 12))
            flags = int(rng.choice([IN_RING, 0, 0]))
            table.admit(StateMsg(v, 1, int(clock.t * 100), 0.0, (0.0, 0.0, 0.0),
                                 (0.0, 0.0, 0.0), 0.0, 0.0, 0, 0, flags))  # fmt: skip
        for grace in (0.0, 0.5, 1.0, 2.0, float(rng.uniform(0, 3))):
            want = {v for v in range(1, 12) if not table.in_ring(v, grace)}
            assert table.out_of_ring(grace) == want
