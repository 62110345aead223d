"""Damping control: closed loop, conventional and robust TISO SDC design, sampled loop, co-simulation."""
