# The demo (`make demo`): 10 simulated PX4s, each flown by its own companion process over
# MAVLink and Zenoh, form a 20 m circle and fly it 150 m along a straight line.
name: demo
vehicles: 10
persona: px4
sim:
  origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
  homes: {layout: random_box, size: 30, min_spacing: 4, seed: 7}
  ready_after: 3
companion:
  swarm: demo
  formation_altitude: 10
  climb_speed: 2.0
  law: {radius: 20, comm_range: 200, v_max: 5, a_max: 3, safety_distance: 3}
  mission:
    path: {kind: line, start: [15, 15], end: [165, 15], spacing: 15}
    transit_speed: 3.0
  safety:
    max_speed_xy: 5
    safety_distance: 3
    geofence: {min_alt: 2, max_alt: 40, centre: [90, 15], radius: 150}
zenoh: {topology: peer, base_port: 7450}
start: operator          # the launcher sends 'start' once every vehicle is ready
time_limit: 150          # s from 'start' to the end of the path
thresholds: {formed_gap_cv: 0.02, formed_radius_rms: 0.025, dwell: 3}
