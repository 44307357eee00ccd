"""Sensed obstacles where a user sees them: the operator station's ledger, the watcher, the
terminal and web monitors, the flight recording and its report (no fleet)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from companion.bus.codec import ARMED, OFFBOARD, StateMsg
from companion.bus.security import ZenohSecurity
from companion.bus.sensed_codec import encode_sensed
from companion.bus.vocabulary import Status, SwarmKeys
from companion.mission.obstacles import CircleObstacle, PolygonObstacle
from companion.mission.path import line_path
from companion.mission.sensing import Sensed
from companion.mission.spec import MissionSpec
from swarm_tools.fleet import report
from swarm_tools.fleet.recording import Recorder, load, meta_for
from swarm_tools.fleet.sensed import Learnt, SensedLedger, SensedObstacle, describe, geometry
from swarm_tools.fleet.watcher import Heard, SwarmWatcher
from swarm_tools.formation_sim.config import Thresholds
from swarm_tools.monitor import obstacle_lines, render
from swarm_tools.web.snapshot import Scene, snapshot

DISC = CircleObstacle(centre=(36.0, 3.0), radius=1.5, margin=2.0, sensed=True)
WALL = PolygonObstacle(points=[(0, 0), (0, 10), (5, 10)], margin=1.0, sensed=True)


def test_the_ledger_names_who_shared_first_when_seen_and_who_knows() -> None:
    led = SensedLedger()
    led.heard(3, [Sensed(0, DISC, 100.0)], now=5.0)
    led.heard(4, [Sensed(0, DISC, 99.0), Sensed(2, WALL, 101.0)], now=6.0)
    led.heard(3, [Sensed(0, DISC, 100.0)], now=7.0)  # again: nothing new learnt
    (disc, wall) = led.obstacles()
    assert (disc.id, disc.first_by, disc.first_heard, disc.seen) == (0, 3, 5.0, 99.0)
    assert disc.known_by == {3, 4} and wall.known_by == {4} and wall.first_by == 4
    assert led.drain() == [Learnt(5.0, 3, 0, 100.0), Learnt(6.0, 4, 0, 99.0),
                           Learnt(6.0, 4, 2, 101.0)]  # fmt: skip
    assert led.drain() == []
    led.heard(4, [], now=8.0)  # a restarted vehicle knows nothing yet
    assert led.obstacles()[0].known_by == {3}
    j = disc.to_json(wall_now=109.0)
    assert j == {
        "id": 0, "kind": "circle", "centre": [36.0, 3.0], "radius": 1.5, "margin": 2.0,
        "first_by": 3, "seen_unix": 99.0, "seen_ago_s": 10.0, "known_by": [3, 4],
    }  # fmt: skip
    assert describe(geometry(WALL)) == "polygon of 3 vertices, margin 1 m"


def test_the_ledger_is_bounded() -> None:
    led = SensedLedger(limit=2)
    led.heard(1, [Sensed(i, DISC, 1.0) for i in range(5)], now=0.0)
    assert [o.id for o in led.obstacles()] == [0, 1] and led.refused == 3


def test_the_watcher_hears_sensed_shares_and_counts_bad_ones() -> None:
    keys = SwarmKeys("unitsensed")
    with SwarmWatcher("unitsensed", [], security=ZenohSecurity(mode="plain")) as w:
        w.session.put(keys.sensed(3), encode_sensed(3, [Sensed(0, DISC, 50.0)]))
        w.session.put(keys.sensed(4), encode_sensed(3, [Sensed(1, DISC, 50.0)]))  # not its own
        w.session.put(keys.sensed(5), b"{")
        w.session.put("swarm/unitsensed/sensed/x", encode_sensed(3, []))
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and sum(w.counters.values()) < 3:
            time.sleep(0.02)
        time.sleep(0.1)
        assert [(o.id, o.first_by, o.known_by) for o in w.sensed] == [(0, 3, {3})]
        assert [(e.vehicle, e.obstacle) for e in w.sensed_learnt()] == [(3, 0)]
        assert dict(w.counters) == {
            "reject_sensed_id_mismatch": 1, "reject_sensed_sensed_json": 1,
            "reject_sensed_key": 1,
        }  # fmt: skip


def _msg(vid: int, north: float, east: float = 3.0) -> StateMsg:
    return StateMsg(vid, 7, 1, 0.0, (north, east, -6.0), (2.0, 0.0, 0.0), 1.0, 1.0, 0, 1,
                    ARMED | OFFBOARD)  # fmt: skip


def _sensed(first_by: int = 3) -> list[SensedObstacle]:
    return [SensedObstacle(1, DISC, 990.0, first_by, 0.0, frozenset({0, 1, 2, 3, 7}))]


@dataclass
class FakeWatcher:
    latest: dict[int, Heard] = field(default_factory=dict)
    alive: set[int] = field(default_factory=set)
    statuses: dict[int, Status] = field(default_factory=dict)
    sensed: list[SensedObstacle] = field(default_factory=list)
    learnt: list[Learnt] = field(default_factory=list)

    def poll(self) -> list[Heard]:
        return []

    def sensed_learnt(self) -> list[Learnt]:
        out, self.learnt = self.learnt, []
        return out


def test_the_terminal_monitor_lists_map_and_sensed_obstacles() -> None:
    mapped = [{"id": 0, **geometry(CircleObstacle(centre=(1.0, 2.0), radius=3.0))}]
    lines = obstacle_lines(mapped, _sensed(), wall=1000.0)
    assert lines == [
        "map obstacle 0: disc at (1, 2), r 3 m, margin 10 m",
        "sensed obstacle 1: disc at (36, 3), r 1.5 m, margin 2 m; first shared by vehicle 3, "
        "seen 10.0 s ago; known to 5: 0-3,7",
    ]
    w = FakeWatcher(latest={0: Heard(_msg(0, 5.0), 999.0)}, alive={0})
    text = render(w, None, 20.0, {}, 1000.0, mapped, _sensed(), wall=1000.0)
    assert text.splitlines()[-2:] == lines and text.splitlines()[-3] == ""
    assert "obstacle" not in render(w, None, 20.0, {}, 1000.0).split("\n", 3)[3]


def test_the_web_snapshot_carries_map_and_sensed_obstacles() -> None:
    mapped = [{"id": 0, **geometry(CircleObstacle(centre=(1.0, 2.0), radius=3.0))}]
    scene = Scene("alpha", 10.0, line_path((0.0, 0.0), (40.0, 0.0), 10.0), {}, mapped)
    s = snapshot(FakeWatcher(), scene, {}, 5.0, _sensed(), wall=1000.0)
    assert s["map_obstacles"] == mapped
    (o,) = s["sensed_obstacles"]
    assert (o["id"], o["kind"], o["first_by"], o["seen_ago_s"]) == (1, "circle", 3, 10.0)
    assert o["known_by"] == [0, 1, 2, 3, 7]
    json.dumps(s, allow_nan=False)
    plain = snapshot(FakeWatcher(), Scene("alpha", 10.0), {}, 5.0)
    assert plain["map_obstacles"] == [] and plain["sensed_obstacles"] == []
    json.dumps(plain, allow_nan=False)


def test_the_page_draws_map_and_sensed_obstacles() -> None:
    page = (Path(report.__file__).parents[1] / "web" / "page.html").read_text()
    assert "s.map_obstacles" in page and "s.sensed_obstacles" in page
    assert 'class: sensed ? "sensed-obstacle" : "map-obstacle"' in page


def _flight(tmp_path: Path) -> Path:
    """A two-vehicle recording in which vehicle 3 senses obstacle 1 and 5 learns it later."""
    mission = MissionSpec.model_validate({
        "path": {"kind": "line", "start": [0, 3], "end": [60, 3], "spacing": 10},
        "obstacles": [{"kind": "circle", "centre": [20, 30], "radius": 1, "margin": 1},
                      DISC.model_dump(mode="json")],
        "sensing": {"range": 20},
    })  # fmt: skip
    law = SimpleNamespace(radius=15.0, v_max=4.0, comm_range=100.0, safety_distance=3.0)
    meta = meta_for("s", 2, law, mission, Thresholds(), 10.0)
    w = FakeWatcher(alive={3, 5})
    folder = tmp_path / "recording"
    rec = Recorder(w, folder, meta)
    for k in range(6):
        now = time.monotonic()
        w.latest = {3: Heard(_msg(3, 10.0 + k), now), 5: Heard(_msg(5, 40.0 + k), now)}
        w.latest[3] = Heard(w.latest[3].msg._replace(seq=k), now)
        w.latest[5] = Heard(w.latest[5].msg._replace(seq=k), now)
        w.statuses = {3: Status(3, "form" if k < 3 else "transit"), 5: Status(5, "form")}
        if k == 2:
            w.learnt = [Learnt(now, 3, 1, 1000.0)]
        if k == 4:
            w.learnt = [Learnt(now, 5, 1, 1000.0)]
        rec.sample()
        time.sleep(0.15)
    w.sensed = _sensed(first_by=3)
    rec.mark_end()
    rec.close()
    return folder


def test_the_flight_report_says_who_sensed_what_and_when_all_knew(tmp_path: Path) -> None:
    rec = load(_flight(tmp_path))
    assert rec.sensed is not None and list(rec.sensed["vehicle"]) == [3, 5]
    tr, t0 = report.trajectory(rec)
    assert tr.obstacles is not None and len(tr.obstacles.map.disc_radius) == 2  # both drawn
    assert tr.sensed_seen is not None and tr.sensed_seen.shape == (2, 1)
    first, last = tr.sensed_seen[:, 0]
    assert 0.2 < first < last < first + 0.6, tr.sensed_seen
    (row,) = report.sensed_table(rec, tr, t0)
    assert (row["id"], row["first_by"], row["known_by"], row["vehicles"]) == (1, 3, 2, 2)
    assert row["first_known_s"] == first and row["all_known_s"] == last
    assert row["geometry"]["first_by"] == 3  # the station's ledger, from meta.json
    text = "\n".join(report._sensed_section([row]))
    assert "## Sensed obstacles" in text
    assert "| 1 | disc at (36, 3), r 1.5 m, margin 2 m | " in text
    assert "vehicle 3" in text and "2 of 2" in text
    ((at, note),) = report.sensed_notes([row])
    assert at == (36.0, 3.0) and note.startswith("sensed 1: vehicle 3 at ") and ", all at " in note


def test_a_flight_in_which_one_never_learnt_reports_nan(tmp_path: Path) -> None:
    folder = _flight(tmp_path)
    rows = (folder / "sensed.csv").read_text().splitlines()
    (folder / "sensed.csv").write_text("\n".join(rows[:2]) + "\n")  # only vehicle 3's
    rec = load(folder)
    tr, t0 = report.trajectory(rec)
    (row,) = report.sensed_table(rec, tr, t0)
    assert row["known_by"] == 1 and math.isnan(row["all_known_s"])
    (folder / "sensed.csv").write_text(rows[0] + "\n")  # nothing heard at all
    rec = load(folder)
    tr, t0 = report.trajectory(rec)
    assert tr.sensed_seen is not None and np.isinf(tr.sensed_seen).all()
    (row,) = report.sensed_table(rec, tr, t0)
    assert row["first_by"] is None and row["known_by"] == 0
