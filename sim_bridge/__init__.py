"""sim_bridge: a kinematic MAVLink autopilot simulator for a fleet (PX4 and ArduPilot)."""
