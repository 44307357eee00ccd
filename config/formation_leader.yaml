# Leader mode offline (issue 15 §1): 10 vehicles on a 20 m circle, only vehicle 0 knows the
# line; it is lost 60 s in and vehicle 1 takes over. `swarm formation --config` this file.
mode: distributed
n: 10
dt: 0.1
seeds: 3
max_time: 300
distributed: {radius: 20, comm_range: 100, v_max: 5, a_max: 3, safety_distance: 2}
vehicle_a_max: 3
comms: {update_rate: 10, delay: 0.1, loss: 0.05, update_jitter: 0.1, stale_after: 1.0}
start: {size: 20, offset: [-10, -10], min_spacing: 3}
removals: [{vehicle: 0, at: 60}]
missions:
  line:
    path: {kind: line, start: [0, 0], end: [150, 0], spacing: 15}
    transit_speed: 2.0
    guidance: leader
    leader: {id: 0, candidates: null, lost_after: 2.0}
  # The same with obstacles of a known map (mission.obstacles, as in path mode): a small one
  # on the line, passed over vehicle by vehicle, and one beside it that shrinks the ring.
  line_obstacles:
    path: {kind: line, start: [0, 0], end: [150, 0], spacing: 15}
    transit_speed: 2.0
    guidance: leader
    leader: {id: 0, candidates: null, lost_after: 2.0}
    obstacles:
      - {kind: circle, centre: [75, 0], radius: 2, margin: 2}
      - {kind: circle, centre: [100, 35], radius: 5, margin: 3}
thresholds: {formed_gap_cv: 0.02, formed_radius_rms: 0.01, dwell: 3}
