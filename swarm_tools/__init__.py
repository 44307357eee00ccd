"""Tools: the `swarm` command, the offline formation simulator, analysis and benchmarks."""
