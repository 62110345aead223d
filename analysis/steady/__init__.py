"""Steady state: power flow, dispatch over the sweep, operating point and initialization."""
