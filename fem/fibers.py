"""Fiber direction fields a0(X) as UFL expressions of the reference coordinates.

Each field returns a unit vector.  The pitch angle tilts the in-plane hoop direction t
toward the axis e: a0 = cos(alpha) t + sin(alpha) e.
"""

from __future__ import annotations

import math
from typing import Any

import ufl

from .errors import SceneError


def _circumferential_z(x, geometry: dict[str, Any]):
    """Hoop direction about the z axis, e_theta = (-y, x, 0)/r."""
    r = ufl.sqrt(x[0] ** 2 + x[1] ** 2)
    return ufl.as_vector((-x[1] / r, x[0] / r, 0.0)), ufl.as_vector((0.0, 0.0, 1.0))


def _square_hoop_x(x, geometry: dict[str, Any]):
    """Tangent to a square centred on the x axis: along z on the faces |y| > |z|, else along y."""
    on_side = ufl.gt(abs(x[1]), abs(x[2]))
    t = ufl.conditional(on_side, 1.0, 0.0) * ufl.as_vector((0.0, 0.0, 1.0)) + \
        ufl.conditional(on_side, 0.0, 1.0) * ufl.as_vector((0.0, 1.0, 0.0))
    return t, ufl.as_vector((1.0, 0.0, 0.0))


FIELDS = {"circumferential_z": _circumferential_z, "square_hoop_x": _square_hoop_x}


def fiber_direction(name: str, x, pitch_deg: float, geometry: dict[str, Any]):
    if name not in FIELDS:
        raise SceneError(f"fibers.direction: unknown field '{name}' (known: {', '.join(FIELDS)})")
    t, e = FIELDS[name](x, geometry)
    a = math.radians(pitch_deg)
    return math.cos(a) * t + math.sin(a) * e if pitch_deg else t
