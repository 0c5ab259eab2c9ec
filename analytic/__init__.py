"""Analytic beam models of the fiber-reinforced bending actuator (see docs/analytic.md)."""
