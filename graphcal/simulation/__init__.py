"""Simulation: the shadow robot, programs run on it, simulated verification and dynamics measurements."""
