"""``swarm monitor --web``: the live map served on 127.0.0.1 (stdlib HTTP, polled JSON)."""
