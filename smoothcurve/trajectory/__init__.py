"""Quasi-static trajectories: a schedule of forces from rest to the target."""
