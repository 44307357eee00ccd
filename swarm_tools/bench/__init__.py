"""Benchmarks: run with ``make bench`` (or ``python -m swarm_tools.bench.<name>``)."""
