"""Finite-strain FEM for soft pneumatic actuators on dolfinx 0.5."""
