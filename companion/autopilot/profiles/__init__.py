"""Per-autopilot profiles and the registry that picks one by what the autopilot says it is.

:func:`profile_for` takes HEARTBEAT.autopilot (MAV_AUTOPILOT), :func:`profile_named` the
name MAVSDK gives it (``Autopilot.PX4.name``); anything else gets an
:class:`UnknownProfile`, which refuses to fly. Only this package compares autopilot kinds.
"""

from __future__ import annotations

from companion.autopilot.profiles.ardupilot import ArduPilotProfile
from companion.autopilot.profiles.base import (
    AutopilotProfile,
    CompanionLoss,
    Health,
    MavCommand,
    StreamPlan,
    param_matches,
    with_position_rate,
)
from companion.autopilot.profiles.px4 import Px4Profile
from companion.autopilot.profiles.unknown import UnknownProfile

__all__ = [
    "UNIDENTIFIED", "ArduPilotProfile", "AutopilotProfile", "CompanionLoss", "Health",
    "MavCommand", "Px4Profile", "StreamPlan", "UnknownProfile", "param_matches", "profile_for",
    "profile_named", "with_position_rate",
]  # fmt: skip

_PX4 = Px4Profile()
_ARDUPILOT = ArduPilotProfile()
_BY_NUMBER: dict[int, AutopilotProfile] = {
    _PX4.mav_autopilot: _PX4,
    _ARDUPILOT.mav_autopilot: _ARDUPILOT,
}
_BY_NAME: dict[str, AutopilotProfile] = {p.name: p for p in (_PX4, _ARDUPILOT)}

UNIDENTIFIED: AutopilotProfile = UnknownProfile(None)
"""The profile of a link whose autopilot has not been heard yet."""


def profile_for(mav_autopilot: int) -> AutopilotProfile:
    """The profile for HEARTBEAT.autopilot: 12 PX4, 3 ArduPilot, else Unknown."""
    return _BY_NUMBER.get(mav_autopilot) or UnknownProfile(mav_autopilot)


def profile_named(name: str) -> AutopilotProfile:
    """The profile for an autopilot named as MAVSDK names it (``PX4``, ``ARDUPILOT``)."""
    return _BY_NAME.get(name.lower()) or UnknownProfile(name)
