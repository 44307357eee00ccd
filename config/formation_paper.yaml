# The seed paper's case: N = 25, Rc = 300 m, R = Rd = 150 m, Vmax = 5 m/s, one step = 1 s
# (so steps equal the paper's iterations), random starts in a 100 m box at the first path
# point, the line (0,0) → (1000,1000) and a sine wave.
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
paper:
  radius: 150
  comm_range: 300
  v_max: 5
  repulsion_constant: 10
missions:
  line:
    path: {kind: line, start: [0, 0], end: [1000, 1000], spacing: 14.142135623730951}
    transit_speed: 2.0
  sine:
    path: {kind: sine, start: [0, 0], length: 1000, amplitude: 100, wavelength: 500, step: 10}
    transit_speed: 2.0
start: {size: 100, offset: [0, 0]}
thresholds: {formed_gap_cv: 0.02, formed_radius_rms: 0.01, dwell: 10}
