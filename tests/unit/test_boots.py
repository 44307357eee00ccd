"""Which boot of a vehicle's daemon is believed (companion.boots): the live one, a restart
even on a computer whose clock went back, never a recording of a boot it replaced."""

from __future__ import annotations

from companion.boots import BOOT_SILENCE, MAX_REMEMBERED, BootOrder
from tests.unit.test_plausibility import _msg, _table


def test_a_later_boot_replaces_at_once_and_the_replaced_one_is_refused_for_good() -> None:
    boots = BootOrder()
    assert boots.refusal(3, 1000, 0.0) is None and not boots.heard(3, 1000, 0.0)
    assert boots.refusal(3, 1010, 0.1) is None and boots.heard(3, 1010, 0.1)
    assert boots.refusal(3, 1000, 0.2) == "old_boot"
    assert boots.refusal(3, 1000, 0.2 + 10 * BOOT_SILENCE) == "old_boot"  # silent or not


def test_an_earlier_boot_waits_for_the_current_one_to_fall_silent() -> None:
    boots = BootOrder()
    boots.heard(3, 1000, 0.0)
    assert boots.refusal(3, 900, BOOT_SILENCE - 0.1) == "old_boot"  # 1000 may still live
    boots.heard(3, 1000, 1.0)  # it does: heard again
    assert boots.refusal(3, 900, 1.0 + BOOT_SILENCE - 0.1) == "old_boot"
    later = 1.0 + BOOT_SILENCE + 0.1
    assert boots.refusal(3, 900, later) is None  # a restart whose clock went back
    assert boots.heard(3, 900, later)
    assert boots.refusal(3, 1000, later + 0.1) == "old_boot"  # though its id is later
    assert boots.refusal(3, 1000, later + 10 * BOOT_SILENCE) == "old_boot"


def test_vehicles_are_apart_and_the_memory_is_bounded() -> None:
    boots = BootOrder()
    boots.heard(1, 1000, 0.0)
    assert boots.refusal(2, 5, 0.0) is None  # another vehicle's boot is its own business
    for vid in range(2, 2 * MAX_REMEMBERED):
        boots.heard(vid, 7, float(vid))
    assert len(boots) == MAX_REMEMBERED
    assert boots.refusal(2 * MAX_REMEMBERED - 1, 6, 2.0 * MAX_REMEMBERED) == "old_boot"


def test_the_table_hears_a_restart_with_its_clock_set_back() -> None:
    table, clock = _table()
    assert table.admit(_msg(boot=1000, seq=500)) is None
    clock.t += 0.05
    assert table.admit(_msg(boot=900, seq=1)) == "old_boot"  # 1000 is live
    clock.t += BOOT_SILENCE + 1.0  # 1000 fell silent (its daemon died), then:
    assert table.admit(_msg(boot=900, seq=2)) is None
    assert table.counters["restarted"] == 1
    clock.t += 0.05
    assert table.admit(_msg(boot=1000, seq=501)) == "old_boot"  # a recording now
    assert table.admit(_msg(boot=900, seq=3)) is None
