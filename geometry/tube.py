"""Verification solids: a plane-strain slice of a thick tube and a thick sphere octant.

Both are cut on their symmetry planes so that only the part the test needs is meshed:
the tube is a sector of angle ``sector_deg`` (90 = a quarter) and one slice of height
``height_mm`` whose faces carry u_z = 0 (plane strain); the sphere is an octant.
"""

from __future__ import annotations

import math

from .errors import require
from .gmsh_io import TagNames, Tags, register


def validate_tube(*, inner_radius_mm: float = 10.0, outer_radius_mm: float = 20.0, height_mm: float = 2.0,
                  sector_deg: float = 90.0) -> None:
    require(inner_radius_mm > 0, f"geometry.inner_radius_mm = {inner_radius_mm} must be positive")
    require(outer_radius_mm > inner_radius_mm,
            f"geometry.outer_radius_mm = {outer_radius_mm} must exceed inner_radius_mm = {inner_radius_mm}")
    require(height_mm > 0, f"geometry.height_mm = {height_mm} must be positive")
    require(sector_deg in (90.0, 180.0, 360.0), f"geometry.sector_deg = {sector_deg} must be 90, 180 or 360")


def build_tube(*, inner_radius_mm: float = 10.0, outer_radius_mm: float = 20.0, height_mm: float = 2.0,
               sector_deg: float = 90.0) -> Tags:
    """Thick tube slice about the z axis, z in [0, height]; sector starting at the +x axis."""
    import gmsh

    occ = gmsh.model.occ
    ang = math.radians(sector_deg)
    outer = occ.addCylinder(0, 0, 0, 0, 0, height_mm, outer_radius_mm, angle=ang)
    inner = occ.addCylinder(0, 0, 0, 0, 0, height_mm, inner_radius_mm, angle=ang)
    (vol,), _ = occ.cut([(3, outer)], [(3, inner)])
    occ.synchronize()
    groups: dict[str, list[int]] = {"inner": [], "outer": [], "bottom": [], "top": [], "sym_y": [], "sym_x": []}
    tol = 1e-6 * outer_radius_mm
    for _, s in gmsh.model.getBoundary([vol], oriented=False):
        x, y, z = occ.getCenterOfMass(2, s)
        xmin, ymin, zmin, xmax, ymax, zmax = occ.getBoundingBox(2, s)
        if abs(zmax - zmin) < tol:
            groups["bottom" if z < 0.5 * height_mm else "top"].append(s)
        elif abs(ymax - ymin) < tol:
            groups["sym_y"].append(s)  # plane y = 0
        elif abs(xmax - xmin) < tol:
            groups["sym_x"].append(s)  # plane x = 0
        elif xmax < 0.5 * (inner_radius_mm + outer_radius_mm):
            # a cylindrical face's radius is its bounding box's x_max (every sector starts at
            # the +x axis); its centre of mass is no guide: for 180 and 360 deg it lies inside
            groups["inner"].append(s)
        else:
            groups["outer"].append(s)
    return _physical({"wall": [vol[1]]}, {k: v for k, v in groups.items() if v})


def validate_sphere(*, inner_radius_mm: float = 10.0, outer_radius_mm: float = 20.0) -> None:
    require(inner_radius_mm > 0, f"geometry.inner_radius_mm = {inner_radius_mm} must be positive")
    require(outer_radius_mm > inner_radius_mm,
            f"geometry.outer_radius_mm = {outer_radius_mm} must exceed inner_radius_mm = {inner_radius_mm}")


def build_sphere(*, inner_radius_mm: float = 10.0, outer_radius_mm: float = 20.0) -> Tags:
    """Thick sphere octant x, y, z >= 0, symmetry planes sym_x, sym_y, sym_z."""
    import gmsh

    occ = gmsh.model.occ
    R = outer_radius_mm
    shell = occ.cut([(3, occ.addSphere(0, 0, 0, R))], [(3, occ.addSphere(0, 0, 0, inner_radius_mm))])[0]
    (vol,), _ = occ.intersect(shell, [(3, occ.addBox(0, 0, 0, R, R, R))])
    occ.synchronize()
    groups: dict[str, list[int]] = {"inner": [], "outer": [], "sym_x": [], "sym_y": [], "sym_z": []}
    tol = 1e-6 * R
    for _, s in gmsh.model.getBoundary([vol], oriented=False):
        bb = occ.getBoundingBox(2, s)
        x, y, z = occ.getCenterOfMass(2, s)
        if abs(bb[3] - bb[0]) < tol:
            groups["sym_x"].append(s)
        elif abs(bb[4] - bb[1]) < tol:
            groups["sym_y"].append(s)
        elif abs(bb[5] - bb[2]) < tol:
            groups["sym_z"].append(s)
        elif math.sqrt(x * x + y * y + z * z) < 0.5 * (inner_radius_mm + R):
            groups["inner"].append(s)
        else:
            groups["outer"].append(s)
    return _physical({"wall": [vol[1]]}, groups)


def _physical(cells: dict[str, list[int]], facets: dict[str, list[int]]) -> Tags:
    import gmsh

    ctags = {name: gmsh.model.addPhysicalGroup(3, ents, i + 1) for i, (name, ents) in enumerate(cells.items())}
    ftags = {name: gmsh.model.addPhysicalGroup(2, ents, 100 + i) for i, (name, ents) in enumerate(facets.items())}
    for name, t in ctags.items():
        gmsh.model.setPhysicalName(3, t, name)
    for name, t in ftags.items():
        gmsh.model.setPhysicalName(2, t, name)
    return Tags(cells=ctags, facets=ftags)


def names_tube(*, sector_deg: float = 90.0, **_: object) -> TagNames:
    """A full ring has no cut faces, a half ring's both lie on y = 0, a quarter has both planes."""
    cuts = {90.0: ("sym_y", "sym_x"), 180.0: ("sym_y",)}.get(sector_deg, ())
    return TagNames(cells=("wall",), facets=("inner", "outer", "bottom", "top", *cuts),
                    mirror=tuple((c, c[-1]) for c in cuts))


def names_sphere(**_: object) -> TagNames:
    return TagNames(cells=("wall",), facets=("inner", "outer", "sym_x", "sym_y", "sym_z"),
                    mirror=(("sym_x", "x"), ("sym_y", "y"), ("sym_z", "z")))


register("tube", validate_tube, build_tube, names_tube)
register("sphere", validate_sphere, build_sphere, names_sphere)
