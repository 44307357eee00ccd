"""Companion: one daemon per vehicle, and the pure collective-motion core it runs."""
