"""The swarm bus: its vocabulary (keys, formats), the state codec, the Zenoh session."""
