# The seed paper's own case as a fleet: 25 simulated PX4s with their own companions, the
# paper's parameters in metres (R = Rd = 150 m, Rc = 300 m, Vmax = 5 m/s), random starts in
# a 100 m box at the first path point, a sine wave (1000 m along x, amplitude 100 m,
# wavelength 500 m). About 7 minutes.
name: paper-sine
vehicles: 25
persona: px4
sim:
  origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
  homes: {layout: random_box, size: 100, min_spacing: 8, seed: 3}
  ports: {api_local: 15580, api_remote: 15540, gcs_local: 18570}  # 14540+i would reach 14550
  ready_after: 3
companion:
  swarm: paper
  formation_altitude: 20
  climb_speed: 3.0
  law: {radius: 150, comm_range: 300, v_max: 5, a_max: 3, safety_distance: 5}
  mission:
    path: {kind: sine, start: [50, 50], length: 1000, amplitude: 100, wavelength: 500, step: 10}
    transit_speed: 4.0
  safety:
    max_speed_xy: 5
    safety_distance: 5
    geofence: {min_alt: 2, max_alt: 60, centre: [550, 50], radius: 900}
zenoh: {topology: router, base_port: 7450}
time_limit: 900
thresholds: {formed_gap_cv: 0.02, formed_radius_rms: 0.01, dwell: 5}
