# Issue 15 §2, sensed: config/formation_obstacles.yaml's three scenarios with every obstacle
# off the map (`sensed: true`): a vehicle knows one only once within `mission.sensing.range`
# (50 m) of its margin, or once a neighbour within Rc shares it (companion.mission.sensing).
# `swarm formation --config` runs and plots them; `python -m swarm_tools.bench.obstacles
# --variant sensed` benchmarks them against the free path.
mode: distributed
n: 25
dt: 1.0
seeds: 5
max_time: 3000
distributed:
  radius: 150
  comm_range: 300
  v_max: 5
  safety_distance: 5
missions:
  obstacle_line:
    path: {kind: line, start: [0, 0], end: [1000, 1000], spacing: 14.142135623730951}
    transit_speed: 2.0
    sensing: {range: 50}
    obstacles:
      - {kind: circle, centre: [500, 500], radius: 25, margin: 10, sensed: true}
  gate_line:
    path: {kind: line, start: [0, 0], end: [1000, 1000], spacing: 14.142135623730951}
    transit_speed: 2.0
    sensing: {range: 50}
    obstacles:
      # two posts across the path at (500, 500); their inner edges 220 m apart
      - kind: polygon
        points: [[578, 422], [648, 352], [620, 324], [550, 394]]
        margin: 10
        sensed: true
      - kind: polygon
        points: [[422, 578], [352, 648], [324, 620], [394, 550]]
        margin: 10
        sensed: true
  field_sine:
    path: {kind: sine, start: [0, 0], length: 1000, amplitude: 100, wavelength: 500, step: 10}
    transit_speed: 2.0
    sensing: {range: 50}
    obstacles:
      - {kind: circle, centre: [250, -60], radius: 20, margin: 10, sensed: true}
      - {kind: circle, centre: [400, 40], radius: 15, margin: 10, sensed: true}
      - {kind: circle, centre: [520, 120], radius: 25, margin: 10, sensed: true}
      - {kind: circle, centre: [700, -30], radius: 20, margin: 10, sensed: true}
      - kind: polygon
        points: [[830, 60], [870, 60], [870, 100], [830, 100]]
        margin: 10
        sensed: true
start: {size: 100, offset: [0, 0]}
thresholds: {formed_gap_cv: 0.02, formed_radius_rms: 0.01, dwell: 10}
