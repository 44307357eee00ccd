"""The simulated fleet: launch, watch, record, report (``swarm fleet``, ``swarm report``)."""
