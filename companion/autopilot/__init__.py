"""Drivers that speak to the vehicle's autopilot (PX4 or ArduPilot)."""
