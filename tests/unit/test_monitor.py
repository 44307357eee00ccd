"""``swarm monitor``'s table, rendered from a fake watcher's state (no network)."""

from __future__ import annotations

from dataclasses import dataclass, field

from companion.bus.codec import ARMED, FORMED, IN_RING, OFFBOARD, StateMsg
from companion.bus.vocabulary import Status
from companion.mission.path import line_path
from swarm_tools.fleet.watcher import Heard
from swarm_tools.monitor import HELD, NAMES, render

NOW = 1000.0


@dataclass
class FakeWatcher:
    latest: dict[int, Heard] = field(default_factory=dict)
    alive: set[int] = field(default_factory=set)
    statuses: dict[int, Status] = field(default_factory=dict)


def _msg(vid: int, flags: int, north: float = 0.0, s: float = 12.0) -> StateMsg:
    return StateMsg(vid, 7, 1, 0.0, (north, 4.0, -9.5), (3.0, 4.0, 0.0), s, 1.0, 0, 1, flags)


def _parse(text: str) -> tuple[list[str], dict[int, dict[str, str]], dict[int, list[str]]]:
    """The header's tokens, each vehicle's row by column name, the lines under each row."""
    lines = text.splitlines()
    header = lines[2].split()
    rows: dict[int, dict[str, str]] = {}
    under: dict[int, list[str]] = {}
    vid = -1
    for line in lines[3:]:
        if line.startswith("    "):
            under[vid].append(line.strip())
            continue
        cells = line.split(maxsplit=len(NAMES) - 1)
        vid = int(cells[0])
        rows[vid], under[vid] = dict(zip(NAMES, cells, strict=True)), []
    return header, rows, under


def test_render_shows_each_vehicles_health_state_and_progress() -> None:
    w = FakeWatcher()
    w.latest[1] = Heard(_msg(1, FORMED | ARMED | OFFBOARD | IN_RING), NOW - 0.25)
    w.latest[2] = Heard(_msg(2, 0, north=20.0), NOW - 3.0)
    w.alive = {1, 3}
    w.statuses[1] = Status(
        1, "transit", reason="neighbourhood formed", phase=1, s=11.9, neighbours=2,
        rejects={"reject_size": 2, "reject_key": 1}, overruns=4, zenoh_reopens=3,
        progress_held="successor 2 not formed", obstacles=(2, 5), states_heard=750,
        states_missed=250,
    )  # fmt: skip
    w.statuses[3] = Status(
        3, "wait_ready", reason="", phase=0, s=0.0, mode="hold", autopilot_link=False,
        autopilot_age=7.25, battery_v=14.2, battery_pct=7.6, gps_fix=1, gps_sats=0,
    )  # fmt: skip
    w.statuses[1] = Status(
        **{**w.statuses[1].to_dict(), "mode": "offboard", "autopilot_link": True,
           "autopilot_age": 0.04, "battery_v": 15.96, "battery_pct": 71.0, "gps_fix": 3,
           "gps_sats": 12},
    )  # fmt: skip
    path = line_path((0.0, 0.0), (40.0, 0.0), 10.0)
    text = render(w, path, 20.0, {1: 10.04, 2: 0.0}, now=NOW)
    header, rows, under = _parse(text)
    assert header == list(NAMES)
    assert "alt[m]" in header and "speed[m/s]" in header and "rate[Hz]" in header
    assert "age[s]" in header and "s/path[m]" in header
    assert set(rows) == {1, 2, 3}, text
    one = rows[1]
    assert (one["up"], one["state"], one["reason"]) == ("yes", "transit", "neighbourhood formed")
    assert (one["armed"], one["offbd"]) == ("yes", "yes")
    assert (one["alt[m]"], one["speed[m/s]"]) == ("9.5", "5.0")
    assert (one["rate[Hz]"], one["age[s]"]) == ("10.0", "0.25")
    assert (one["s/path[m]"], one["phase"]) == ("12.0/40.0", "transit")
    assert (one["obstacles"], one["rej"], one["ovr"], one["nbrs"]) == ("2,5", "3", "4", "2")
    assert one["reopens"] == "3" and one["lost[%]"] == "25.0"
    assert under[1] == [f"{HELD} successor 2 not formed"]
    assert (one["mode"], one["ap"], one["ap_age[s]"]) == ("offboard", "ok", "0.0")
    assert (one["batt[V]"], one["batt[%]"], one["gps"], one["sats"]) == ("16.0", "71", "3d", "12")
    for unit in ("ap_age[s]", "batt[V]", "batt[%]"):
        assert unit in header
    # Heard but without a status, and its token gone: the link columns still tell.
    two = rows[2]
    assert (two["up"], two["state"], two["armed"], two["offbd"]) == ("no", "-", "no", "no")
    assert (two["age[s]"], two["north[m]"], two["reason"]) == ("3.00", "20.0", "-")
    assert under[2] == []
    # A status but no state message yet: progress from the status, no flight data.
    three = rows[3]
    assert (three["state"], three["armed"], three["alt[m]"], three["age[s]"]) == (
        "wait_ready", "-", "-", "-",
    )  # fmt: skip
    assert (three["s/path[m]"], three["phase"], three["obstacles"]) == ("0.0/40.0", "form", "-")
    assert (three["mode"], three["ap"], three["ap_age[s]"]) == ("hold", "lost", "7.2")
    assert (three["batt[V]"], three["batt[%]"], three["gps"], three["sats"]) == (
        "14.2", "8", "nofix", "0",
    )  # fmt: skip
    # Heard, without a status: nothing is known of its autopilot.
    assert [two[k] for k in ("mode", "ap", "batt[V]", "gps", "sats", "reopens")] == ["-"] * 6
    assert rows[3]["reopens"] == "0" and rows[3]["lost[%]"] == "-"  # none heard yet


def test_render_without_a_path_or_vehicles() -> None:
    w = FakeWatcher()
    w.latest[0] = Heard(_msg(0, ARMED, s=3.5), NOW)
    _, rows, _ = _parse(render(w, None, 20.0, {}, now=NOW))
    assert rows[0]["s/path[m]"] == "3.5/-" and rows[0]["rate[Hz]"] == "0.0"
    header, rows, _ = _parse(render(FakeWatcher(), None, 20.0, {}, now=NOW))
    assert header == list(NAMES) and rows == {}


def test_a_vehicles_own_text_cannot_break_the_table_or_the_terminal() -> None:
    w = FakeWatcher(alive={4})
    w.statuses[4] = Status(
        4, "hold on\n 9 yes transit", reason="\x1b[2Jbye\nnow ", phase=1,
        progress_held="x\r\n 9 fake row",
    )  # fmt: skip
    text = render(w, None, 20.0, {}, now=NOW)
    assert "\x1b" not in text and "\r" not in text
    _, rows, under = _parse(text)
    assert set(rows) == {4}
    assert rows[4]["state"] == "hold_on?_9_yes_trans"  # one word, cut to 20 characters
    assert rows[4]["reason"] == "?[2Jbye?now"
    assert text.splitlines()[0].startswith("hold_on?_9_yes_trans 1 |")  # the summary too
    assert under[4] == [f"{HELD} x?? 9 fake row"]
