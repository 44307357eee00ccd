# Issue 15 §2 flown as a fleet: 10 simulated PX4s, each flown by its own companion process
# over MAVLink and Zenoh, form a 15 m circle and pass an obstacle on the line (a 1.5 m
# disc with a 2 m margin, small enough for the ring to pass over it vehicle by vehicle).
# `swarm fleet --config config/fleet_obstacle.yaml`; figures in docs/benchmarks/README.md.
name: obstacle
vehicles: 10
persona: px4
sim:
  homes: {layout: grid, spacing: 5}
  ready_after: 1
companion:
  swarm: obstacle
  formation_altitude: 6
  climb_speed: 2.0
  law: {radius: 15, comm_range: 100, v_max: 4, a_max: 3, safety_distance: 3}
  mission:
    path: {kind: line, start: [8, 3], end: [58, 3], spacing: 10}
    transit_speed: 2.0
    obstacles:
      - {kind: circle, centre: [36, 3], radius: 1.5, margin: 2}
  safety: {max_speed_xy: 5, safety_distance: 3}
zenoh: {topology: peer, base_port: 7470}
time_limit: 150
thresholds: {formed_gap_cv: 0.05, formed_radius_rms: 0.05, dwell: 2}
