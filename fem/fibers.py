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


def _circumferential_x(x, geometry: dict[str, Any]):
    """Hoop direction about the x axis, e_theta = (0, z, -y)/r: around a limb along x (the cuff
    wrapped on a leg); the axis e = e_x."""
    r = ufl.sqrt(x[1] ** 2 + x[2] ** 2)
    return ufl.as_vector((0.0, x[2] / r, -x[1] / r)), ufl.as_vector((1.0, 0.0, 0.0))


def _square_hoop_x(x, geometry: dict[str, Any]):
    """Hoop direction of a square tube along x, centred at (y_c, 0), y_c = wo/2 (the actuator):
    along z on the top and bottom walls (|y - y_c| > |z|), along y on the side walls.

    The diagonals |y - y_c| = |z| hold quadrature points: the grid's corner boxes are cut into
    tetrahedra symmetric about them, and symmetric rules put points on a cell's planes of
    symmetry.  There the comparison is a tie that rounding decides, so the compiler's flags
    chose the direction (measured on 8-10-16 at 4 mm: the residual moved by 3.2e-3 relative
    between -O2 and -O3 -march=native, which contracts to fused multiply-adds).  A margin of
    1e-9 mm, far above rounding (1e-14 mm here) and far below any element, gives a tie to the
    side walls whatever the arithmetic."""
    yc = 0.5 * geometry.get("wo_mm", 16.0)
    top_bottom = ufl.gt(abs(x[1] - yc), abs(x[2]) + 1e-9)
    t = ufl.conditional(top_bottom, 1.0, 0.0) * ufl.as_vector((0.0, 0.0, 1.0)) + \
        ufl.conditional(top_bottom, 0.0, 1.0) * ufl.as_vector((0.0, 1.0, 0.0))
    return t, ufl.as_vector((1.0, 0.0, 0.0))


def _constant(axis: int):
    e = [0.0, 0.0, 0.0]
    e[axis] = 1.0
    ortho = [0.0, 0.0, 0.0]
    ortho[(axis + 1) % 3] = 1.0
    return lambda x, geometry: (ufl.as_vector(e), ufl.as_vector(ortho))


FIELDS = {"circumferential_z": _circumferential_z, "circumferential_x": _circumferential_x,
          "square_hoop_x": _square_hoop_x,
          "x": _constant(0), "y": _constant(1), "z": _constant(2)}


def helix_angle_deg(name: str, lead_mm: float, geometry: dict[str, Any]) -> float:
    """Tilt from the hoop of a helix that advances ``lead_mm`` per turn around the fiber wall:
    atan(lead / perimeter), the perimeter of the square fiber wall being 4 wf."""
    if name != "square_hoop_x":
        raise SceneError(f"fibers.lead_mm: a helix lead needs direction 'square_hoop_x' (got '{name}')")
    return math.degrees(math.atan(lead_mm / (4.0 * geometry.get("wf_mm", 10.0))))


def fiber_direction(name: str, x, pitch_deg: float, geometry: dict[str, Any], lead_mm: float = 0.0):
    if name not in FIELDS:
        raise SceneError(f"fibers.direction: unknown field '{name}' (known: {', '.join(FIELDS)})")
    t, e = FIELDS[name](x, geometry)
    if lead_mm:
        pitch_deg = helix_angle_deg(name, lead_mm, geometry)
    a = math.radians(pitch_deg)
    return math.cos(a) * t + math.sin(a) * e if pitch_deg else t
