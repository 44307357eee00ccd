"""Helpers shared by companion, sim_bridge and tools, with no dependency on any of them."""
