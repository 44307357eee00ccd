# One vehicle's companion daemon: `swarm companion --config config/companion.yaml --vehicle-id N`.
swarm: alpha
rate_hz: 20
# Our state every N-th tick (1..10), and at once when urgent or changed. auto: the largest N
# with states at most 0.1 s apart (2 at 20 Hz, 1 at 10 Hz, 5 at 50 Hz); wider values are
# warned of at start (offline under 20 % loss, 0.2 s apart missed targets; docs/companion.md).
publish_every: auto
formation_altitude: 10
auto_start: false          # wait for the operator's "start" on swarm/alpha/cmd
on_arrival: hold
origin: {lat: 47.397742, lon: 8.545594, alt: 488.0}
law: {radius: 20, comm_range: 200, v_max: 5, a_max: 3, safety_distance: 3}
mission:
  path: {kind: line, start: [0, 0], end: [150, 0], spacing: 15}
  transit_speed: 2.0
safety:
  max_speed_xy: 5
  safety_distance: 3
  geofence: {min_alt: 2, max_alt: 60, centre: [75, 0], radius: 200}
autopilot: {url: "udpin:127.0.0.1:14540"}
zenoh: {mode: peer, listen: ["tcp/127.0.0.1:7447"], connect: [], multicast_scouting: false, lease_ms: 2000, gossip: routers}
