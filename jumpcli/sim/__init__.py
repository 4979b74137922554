"""Simulation: the MuJoCo scene and the simulated robot (the one package that touches MuJoCo)."""
