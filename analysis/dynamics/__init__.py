"""Nonlinear time-domain simulation: events and scenarios, the simulator, trajectories."""
