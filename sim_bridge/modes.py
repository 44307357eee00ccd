"""Flight modes as the simulator understands them, whatever the persona calls them."""

from __future__ import annotations

from enum import Enum


class FlightMode(Enum):
    """What the vehicle does; each persona maps these to its own custom_mode numbers."""

    MANUAL = "manual"  # no RC in the simulator: hovers where it is
    STABILIZED = "stabilized"
    ALTITUDE = "altitude"
    POSITION = "position"
    HOLD = "hold"  # PX4 AUTO.LOITER, ArduPilot LOITER
    BRAKE = "brake"  # ArduPilot BRAKE: stop, then hold
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL = "rtl"
    MISSION = "mission"  # no missions are simulated: holds
    OFFBOARD = "offboard"  # PX4 OFFBOARD, ArduPilot GUIDED


HOLDING = {
    FlightMode.MANUAL, FlightMode.STABILIZED, FlightMode.ALTITUDE, FlightMode.POSITION,
    FlightMode.HOLD, FlightMode.BRAKE, FlightMode.MISSION,
}  # fmt: skip
