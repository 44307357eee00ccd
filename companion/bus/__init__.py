"""Neighbour sharing: the state message codec (pure) and, later, the Zenoh session."""
