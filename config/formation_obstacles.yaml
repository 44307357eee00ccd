# Issue 15 §2: the seed paper's case (N = 25, R = 150 m, Rc = 300 m, 1 s steps) with obstacles
# of a known map, each with a margin: one obstacle on the line path, a gate narrower than the
# circle (posts 220 m apart against a 300 m ring), and a field of five on the sine path.
# Small obstacles (radius + margin ≤ 0.3 R) are passed over by the ring, vehicle by vehicle;
# larger ones shrink it (mission.avoidance). `swarm formation --config` runs and plots them.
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
    obstacles:
      - {kind: circle, centre: [500, 500], radius: 25, margin: 10}
  gate_line:
    path: {kind: line, start: [0, 0], end: [1000, 1000], spacing: 14.142135623730951}
    transit_speed: 2.0
    obstacles:
      # two posts across the path at (500, 500); their inner edges 220 m apart
      - kind: polygon
        points: [[578, 422], [648, 352], [620, 324], [550, 394]]
        margin: 10
      - kind: polygon
        points: [[422, 578], [352, 648], [324, 620], [394, 550]]
        margin: 10
  field_sine:
    path: {kind: sine, start: [0, 0], length: 1000, amplitude: 100, wavelength: 500, step: 10}
    transit_speed: 2.0
    obstacles:
      - {kind: circle, centre: [250, -60], radius: 20, margin: 10}
      - {kind: circle, centre: [400, 40], radius: 15, margin: 10}
      - {kind: circle, centre: [520, 120], radius: 25, margin: 10}
      - {kind: circle, centre: [700, -30], radius: 20, margin: 10}
      - kind: polygon
        points: [[830, 60], [870, 60], [870, 100], [830, 100]]
        margin: 10
start: {size: 100, offset: [0, 0]}
thresholds: {formed_gap_cv: 0.02, formed_radius_rms: 0.01, dwell: 10}
