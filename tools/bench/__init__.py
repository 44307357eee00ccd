"""Benchmarks: run with ``make bench`` (or ``python -m tools.bench.<name>``)."""
