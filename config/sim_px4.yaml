# A simulated fleet for `swarm sim --config config/sim_px4.yaml`.
vehicles: 10
persona: px4
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
homes: {layout: random_box, size: 40, min_spacing: 4, seed: 1}
ports: {host: 127.0.0.1, api_local: 14580, api_remote: 14540, gcs_local: 18570, gcs_remote: 14550}
physics_rate: 50
ready_after: 5
params: {COM_OF_LOSS_T: 1.0, COM_OBL_RC_ACT: 5}
faults:
  # vehicle 3 loses GPS one minute in, for 10 s
  - {vehicle: 3, kind: gps_loss, at: 60, duration: 10}
control_port: 14600
