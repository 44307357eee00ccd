"""The cheaper forms of tick work say what the forms they replace said."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from companion.tick_log import TickLog, TickRecord


def test_a_tick_record_is_written_as_asdict_would(tmp_path: Path) -> None:
    rec = TickRecord(
        t=1.5, state="form", phase=0, s=0.0, centre_speed=0.0, own=[1.0, 2.0, -3.0, 0, 0, 0],
        neighbours=[1, 2], cmd_law=[0.1, 0.2, 0.0], reasons=["caps"], early="departed",
    )  # fmt: skip
    log = TickLog(str(tmp_path / "t.jsonl"))
    log.write(rec)
    log.close()
    assert json.loads((tmp_path / "t.jsonl").read_text()) == asdict(rec)


def test_heard_from_in_one_pass_equals_field_by_field() -> None:
    from companion.bus.codec import FORMED, StateMsg
    from companion.flight import heard_from
    from companion.neighbours import Entry

    def entry(v: int) -> Entry:
        pos, vel = (float(v), -float(v), -8.0), (0.5, v / 10, 0.0)
        msg = StateMsg(v, 1, 1, 0.0, pos, vel, 3.0 * v, 0.2, 0, v % 3, FORMED * (v % 2))
        return Entry(msg, 10.0 - v / 100)

    entries = [entry(v) for v in range(1, 6)]
    h = heard_from(entries, 10.0)
    assert h.pos.shape == (1, 5, 2) and h.pos[0].tolist() == [list(e.msg.pos[:2]) for e in entries]
    assert h.vel[0].tolist() == [list(e.msg.vel[:2]) for e in entries]
    assert h.ids[0].tolist() == [1, 2, 3, 4, 5] and h.ids.dtype == np.int64
    assert h.age[0].tolist() == pytest.approx([10.0 - e.received for e in entries])
    assert h.phase[0].tolist() == [e.msg.phase for e in entries]
    assert h.s[0].tolist() == [e.msg.s for e in entries] and h.speed[0].tolist() == [0.2] * 5
    assert h.formed[0].tolist() == [e.msg.formed for e in entries] and h.valid.all()
    empty = heard_from([], 10.0)
    assert empty.pos.shape == (1, 0, 2) and empty.ids.shape == (1, 0)


def test_the_ned_frame_agrees_with_pymap3d_to_rounding() -> None:
    from swarm_common.geodesy import GeoPoint, NedFrame, geodetic_to_ned

    rng = np.random.default_rng(2)
    for _ in range(2000):
        o = GeoPoint(rng.uniform(-85, 85), rng.uniform(-180, 180), rng.uniform(-100, 3000))
        lat, lon = o.lat_deg + rng.normal(0, 0.02), o.lon_deg + rng.normal(0, 0.02)
        alt = o.alt_m + rng.normal(0, 100)
        got, want = NedFrame(o).ned(lat, lon, alt), geodetic_to_ned(lat, lon, alt, o)
        assert np.abs(np.subtract(got, want)).max() < 1e-6, (o, lat, lon, alt)
    o = GeoPoint(47.397742, 8.545594, 488.0)
    assert NedFrame(o).ned(o.lat_deg, o.lon_deg, o.alt_m) == (0.0, 0.0, -0.0)


def test_one_arc_length_on_a_path_is_what_an_array_of_them_gives() -> None:
    from companion.mission.path import Path, line_path, sine_path

    paths = [
        line_path((0.0, 0.0), (1000.0, 1000.0), 10.0),
        sine_path((0.0, 0.0), 300.0, 20.0, 100.0, 5.0),
        Path(np.array([[1.0, 2.0], [1.0, 2.0], [5.0, 2.0]])), Path(np.array([[3.0, 4.0]])),
    ]  # fmt: skip
    rng = np.random.default_rng(5)
    for path in paths:
        length = path.length
        values = [0.0, -0.0, -1.0, length, length + 3.0, np.nan, np.inf, -np.inf]
        values += [c + d for c in path.cumulative for d in (0.0, -1e-10, 1e-10)]
        values += list(rng.uniform(-10.0, length + 10.0, 300))
        for x in values:
            one, many = np.array([x]), np.array([x, x])
            for name in ("point", "tangent", "segment", "waypoint_index"):
                got, want = getattr(path, name)(one), getattr(path, name)(many)[:1]
                assert got.dtype == want.dtype and got.tobytes() == want.tobytes(), (name, x)
            assert path.point(np.array(x)).tobytes() == path.point(many)[0].tobytes()
            assert int(path.waypoint_index(np.array(x))) == int(path.waypoint_index(many)[0])


def test_the_slot_of_one_egos_neighbour_is_what_the_batch_finds() -> None:
    from types import SimpleNamespace

    from companion.mission.vehicle_step import _slot_of

    rng = np.random.default_rng(9)
    for _ in range(500):
        k = int(rng.integers(1, 6))
        valid, ids = rng.random((1, k)) < 0.7, rng.integers(0, 4, size=(1, k))
        wanted = rng.integers(-1, 5, size=1)
        one = _slot_of(SimpleNamespace(valid=valid, ids=ids), wanted)  # type: ignore[arg-type]
        two = SimpleNamespace(valid=np.repeat(valid, 2, axis=0), ids=np.repeat(ids, 2, axis=0))
        batch = _slot_of(two, np.repeat(wanted, 2))  # type: ignore[arg-type]
        assert one.dtype == batch.dtype and one.tolist() == batch[:1].tolist()
