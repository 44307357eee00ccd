"""The command gate's "obeyed once" across wall-clock steps (a wrong GPS or NTP time and
its correction), with injected wall and monotonic clocks."""

from __future__ import annotations

from companion.bus.interface import OperatorCommand
from companion.mission.states import Command
from companion.observe import LIFETIME, CommandGate


class Clocks:
    """A wall clock that can step and a monotonic one that only moves on."""

    def __init__(self) -> None:
        self.wall_s, self.mono_s = 1_000_000.0, 50.0

    def wall(self) -> float:
        return self.wall_s

    def mono(self) -> float:
        return self.mono_s

    def wait(self, s: float) -> None:
        self.wall_s += s
        self.mono_s += s


def _gate(capacity: int = 4096) -> tuple[CommandGate, Clocks]:
    c = Clocks()
    return CommandGate(c.wall, capacity, clock=c.mono), c


def _cmd(cid: str, expires: float, what: Command = Command.HOLD) -> OperatorCommand:
    return OperatorCommand(what, cid, expires)


def test_a_step_forward_then_back_does_not_make_an_obeyed_command_valid_again() -> None:
    gate, c = _gate()
    hold = _cmd("h1", c.wall_s + 10.0)
    assert gate.refusal(hold) is None
    c.wall_s += 3600.0  # a wrong time: the hold looks long expired
    assert gate.refusal(_cmd("x", c.wall_s - 100.0)) == "expired"
    c.wall_s -= 3600.0  # the correction: the hold is valid on the wall clock again
    c.wait(1.0)
    assert gate.refusal(hold) == "replayed"  # before: forgotten at the step, obeyed again


def test_a_step_back_after_the_expiry_does_not_make_an_obeyed_command_valid_again() -> None:
    gate, c = _gate()
    hold = _cmd("h1", c.wall_s + 10.0)
    assert gate.refusal(hold) is None
    c.wait(2 * LIFETIME)  # expired on both clocks
    assert gate.refusal(hold) == "expired"
    assert gate.refusal(_cmd("s1", c.wall_s + 10.0, Command.START)) is None
    c.wall_s -= 2 * LIFETIME + 5.0  # a wrong time, behind: the recorded hold looks valid
    assert gate.refusal(hold) == "replayed"  # before: forgotten once expired, obeyed again


def test_a_new_command_is_obeyed_as_soon_as_a_wrong_wall_clock_is_corrected() -> None:
    gate, c = _gate()
    assert gate.refusal(_cmd("s1", c.wall_s + 10.0, Command.START)) is None
    real = c.wall_s
    c.wall_s += 3600.0  # our clock is wrong: the operator's new hold looks expired to us
    assert gate.refusal(_cmd("h1", real + 10.0)) == "expired"
    c.wall_s, c.mono_s = real + 2.0, c.mono_s + 2.0  # corrected 2 s later
    assert gate.refusal(_cmd("h2", c.wall_s + 10.0)) is None  # the repeat, a new id: obeyed
    assert gate.refusal(_cmd("l1", c.wall_s + 10.0, Command.LAND)) is None
    assert gate.refusal(_cmd("h2", c.wall_s + 10.0)) == "replayed"


def test_a_full_gate_forgets_only_ids_obeyed_a_lifetime_ago() -> None:
    gate, c = _gate(capacity=3)
    cmds = [_cmd(f"c{k}", c.wall_s + 50.0) for k in range(3)]
    assert [gate.refusal(k) for k in cmds] == [None, None, None]
    c.wall_s += 3600.0  # a wall-clock step frees nothing
    assert gate.refusal(_cmd("d", c.wall_s + 10.0)) == "too_many"
    c.wall_s -= 3600.0
    c.mono_s += LIFETIME
    assert gate.refusal(_cmd("d", c.wall_s + 10.0)) is None  # c0 made room
    assert gate.refusal(cmds[1]) == "replayed" and gate.refusal(cmds[2]) == "replayed"
