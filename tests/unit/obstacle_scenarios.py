"""The fleet's obstacle scenario (`config/fleet_obstacle.yaml`) as an offline experiment:
10 vehicles on a 15 m ring pass a 1.5 m disc (2 m margin) on a 50 m line."""

from __future__ import annotations

from typing import Any

from swarm_tools.formation_sim.config import FormationSimConfig

DISC: dict[str, Any] = {"kind": "circle", "centre": [36, 3], "radius": 1.5, "margin": 2}


def fleet_obstacle_offline(max_time: float, **mission: Any) -> FormationSimConfig:
    """The scenario as mission ``obst``; ``mission`` keys override its mission's."""
    return FormationSimConfig.model_validate(
        {
            "n": 10, "dt": 0.1, "max_time": max_time,
            "distributed": {"radius": 15, "comm_range": 100, "v_max": 4, "a_max": 3,
                            "safety_distance": 3},
            "vehicle_a_max": 3,
            "comms": {"update_rate": 10, "delay": 0.1, "stale_after": 1.0},
            "start": {"size": 20, "offset": [-10, -10], "min_spacing": 5},
            "missions": {"obst": {
                "path": {"kind": "line", "start": [8, 3], "end": [58, 3], "spacing": 10},
                "transit_speed": 2.0,
                "obstacles": [DISC],
                **mission,
            }},
            "thresholds": {"formed_gap_cv": 0.05, "formed_radius_rms": 0.05, "dwell": 2},
        }
    )  # fmt: skip
