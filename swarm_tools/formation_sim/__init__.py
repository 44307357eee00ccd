"""Offline swarm simulator: the real law, vectorised over N, in simulated time."""
