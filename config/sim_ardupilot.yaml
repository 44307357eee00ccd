# ArduCopter persona: streams only what a client asks for, ready about 30 s after boot.
vehicles: 5
persona: ardupilot
homes: {layout: grid, spacing: 5}
ready_after: 30
