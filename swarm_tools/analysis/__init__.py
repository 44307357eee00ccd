"""Formation metrics and the bottleneck assignment time T*: pure functions on arrays."""
