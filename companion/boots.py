"""Which boot of a vehicle's daemon to believe: the live one, never a recording of another.

A state carries its daemon's boot id, the wall-clock second it started
(:func:`companion.publisher.boot_id`). Boots are believed in the order they *arrive*:

* the first boot heard is the vehicle's current one;
* a boot with a later id replaces it at once: the daemon restarted;
* a boot with an earlier id is refused while the current one is heard. Once the current
  boot has been silent for ``silence`` seconds, an earlier id never heard before replaces
  it too: a daemon restarted on a computer whose clock went back (a board without a
  real-time clock reboots to its last saved time until NTP or GPS sets it). Refusing it
  for good, as a plain "earlier is older" rule does, would leave a flying vehicle unheard;
* a boot that has been replaced is refused from then on, whatever its id: a recording.

Pure: times are the receiver's monotonic clock, passed in. Bounded: at most
``MAX_REMEMBERED`` vehicles, ``RETIRED_PER_VEHICLE`` replaced boots each.
"""

from __future__ import annotations

from collections import deque

from companion.plausibility import serial_newer

BOOT_SILENCE = 5.0  # s the current boot is silent before an earlier, unheard one may replace it
RETIRED_PER_VEHICLE = 8
MAX_REMEMBERED = 1024


class BootOrder:
    """The current boot of every vehicle heard, and the boots each has replaced."""

    def __init__(self, silence: float = BOOT_SILENCE) -> None:
        self.silence = silence
        # vehicle → (boot, last heard); the neighbour table reads it for a state of the current
        # boot (no refusal) and renews its time (what heard() does for it)
        self.current: dict[int, tuple[int, float]] = {}
        self._retired: dict[int, deque[int]] = {}

    def refusal(self, vehicle: int, boot: int, now: float) -> str | None:
        """Why a state of ``boot`` is not from the vehicle's live daemon (None: it may be)."""
        current = self.current.get(vehicle)
        if current is None or boot == current[0]:
            return None
        if boot in self._retired.get(vehicle, ()):
            return "old_boot"
        if serial_newer(boot, current[0]):
            return None
        return None if now - current[1] > self.silence else "old_boot"

    def heard(self, vehicle: int, boot: int, now: float) -> bool:
        """A state of ``boot`` was accepted at ``now``; True if it replaced another boot."""
        current = self.current.get(vehicle)
        replaced = current is not None and current[0] != boot
        if current is not None and replaced:
            retired = self._retired.setdefault(vehicle, deque(maxlen=RETIRED_PER_VEHICLE))
            retired.append(current[0])
        self.current[vehicle] = (boot, now)
        if len(self.current) > MAX_REMEMBERED:
            self._forget_one(keep=vehicle)
        return replaced

    def reinstate(self, vehicle: int, boot: int, now: float) -> None:
        """``boot`` is a live daemon after all (a second one under this id, the first gone
        silent: :mod:`companion.twins`): it is the current boot, no longer refused."""
        retired = self._retired.get(vehicle)
        if retired is not None and boot in retired:
            retired.remove(boot)
        self.heard(vehicle, boot, now)

    def __len__(self) -> int:
        return len(self.current)

    def _forget_one(self, keep: int) -> None:
        """The vehicle heard longest ago goes (a flood of made-up ids cannot grow this)."""
        oldest = min((v for v in self.current if v != keep), key=lambda v: self.current[v][1])
        del self.current[oldest]
        self._retired.pop(oldest, None)
