"""Autopilot personas: one module per autopilot family's quirks."""

from sim_bridge.personas.ardupilot import ArduPilot
from sim_bridge.personas.base import Persona, Setpoint
from sim_bridge.personas.px4 import PX4

PERSONAS: dict[str, type[Persona]] = {"px4": PX4, "ardupilot": ArduPilot}

__all__ = ["PERSONAS", "PX4", "ArduPilot", "Persona", "Setpoint"]
