"""Smooth-trajectory co-simulation: planner, physics, FMUs, zenoh master."""

__version__ = "0.1.0"
