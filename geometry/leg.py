"""The compression cuff wrapped on a lower leg: soft tissue (skin, fat, muscle) around a rigid
bone, the cuff's chambers pressing on the skin (builder ``leg``; docs/cuff.md, "The cuff on a
leg").

Built flat, meshed, then wrapped.  The grid coordinates are (x, s, r): x along the limb, s the
arc length around it measured on the skin (radius ``skin_radius_mm`` = R), r the radius.  After
meshing every node is mapped to

    X = x,   Y = r sin(s / R),   Z = r cos(s / R),

so the chamber's centre line faces +Z and s = 0 and s = pi R both lie on the plane Y = 0: the
half model (s in [0, pi R]) has one symmetry plane, Y = 0.  The map bends every grid cell
onto the cylinder, so each element is a straight-sided (P1-geometry) tetrahedron between mapped
nodes: the cylinder is faceted, and every layer keeps its thickness at the nodes.  The wrapped
cuff is taken stress-free in its wrapped shape (the bending prestress of wrapping the 7 mm sheet
onto R, strains of about +-t / 2R, is left out), snug on the skin with no strap pretension.

Through the radius, outward:

    bone    r = bone_radius_mm                 rigid: its surface is fixed (facet ``bone``)
    muscle  r in [bone, R - skin - fat]
    fat     r in [R - skin - fat, R - skin]
    skin    r in [R - skin, R]
    medium  r in [R, R + medium_mm]            the contact between cuff and skin: a thin layer
                                               bonded to both (mesh tying at the initial contact);
                                               its stiffness is the scene's material (shipped: the
                                               skin's shear modulus, so no slip; the skin's
                                               tensile area says where the cuff would lift off)
    the cuff, from R_c = R + medium_mm:
      under a chamber (s < H/2):  top [R_c, + top_mm], wall and air [.., + depth_mm],
                                  base [.., + base_mm] (the fabric-reinforced outer layer)
      the seam (H/2 < s < H/2 + seam_mm): base through the cuff's full thickness, where the
                                  base steps down from over the chamber onto the skin
      the strap (s > H/2 + seam_mm): base [R_c, R_c + base_mm], on the skin; with the chambers'
                                  base it closes a ring around the leg, whose hoop tension holds
                                  the inflating chambers to the leg

Each chamber covers ``chamber_height_mm`` of the circumference (centred on s = 0, measured on
the skin) and ``chamber_width_mm`` along the limb; between chambers the base spans the gap at
its outer radius.  ``model = "single"``: one inner chamber of the six: x in [0, pitch / 2], the
planes x = 0 (``sym_x``) and x = pitch / 2 (``period``) are symmetry planes, so a quarter of one
ring is meshed.  ``model = "B"``: the six separate chambers stacked along the limb (ankle at -x,
knee at +x), with ``margin_mm`` of leg beyond each end of the cuff (``leg_end``: a cut through a
long leg); each chamber's air and skin contact carry its index, ``cavity_k``,
``skin_contact_k``, k = 1 (distal) .. n.  ``skin_strap`` is the skin under the rest of the cuff
(seam, strap, gaps), ``skin_free`` the skin beyond it.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np

from .errors import require
from .gmsh_io import TagNames, Tags, register
from .grid import grid_boxes, physical_groups, transfinite

MODELS = ("single", "B")
REGIONS = ("muscle", "fat", "skin", "medium", "top", "wall", "base")
TISSUE = ("muscle", "fat", "skin")


def validate_leg(*, model: str = "single", chambers: int = 6, chamber_width_mm: float = 65.0,
                 chamber_height_mm: float = 190.0, gap_mm: float = 10.0, wall_mm: float = 1.0, base_mm: float = 3.0,
                 depth_mm: float = 3.0, top_mm: float = 1.0, skin_radius_mm: float = 57.3, bone_radius_mm: float = 15.0,
                 skin_mm: float = 1.5, fat_mm: float = 6.0, margin_mm: float = 30.0, medium_mm: float = 0.5,
                 seam_mm: float = 5.0, thickness_size_mm: float = 3.0, tissue_size_mm: float = 8.0) -> None:
    require(model in MODELS, f"geometry.model = '{model}' must be one of {', '.join(MODELS)}")
    require(isinstance(chambers, int) and chambers >= 1, f"geometry.chambers = {chambers} must be a positive integer")
    for name, v in (("chamber_width_mm", chamber_width_mm), ("chamber_height_mm", chamber_height_mm),
                    ("gap_mm", gap_mm), ("wall_mm", wall_mm), ("base_mm", base_mm), ("depth_mm", depth_mm),
                    ("top_mm", top_mm), ("skin_radius_mm", skin_radius_mm), ("bone_radius_mm", bone_radius_mm),
                    ("skin_mm", skin_mm), ("fat_mm", fat_mm), ("margin_mm", margin_mm), ("medium_mm", medium_mm),
                    ("seam_mm", seam_mm),
                    ("thickness_size_mm", thickness_size_mm), ("tissue_size_mm", tissue_size_mm)):
        require(v > 0, f"geometry.{name} = {v} must be positive")
    require(2 * wall_mm < min(chamber_width_mm, chamber_height_mm),
            f"geometry.wall_mm = {wall_mm}: two walls do not fit in a {chamber_width_mm} x {chamber_height_mm} mm "
            "chamber")
    require(bone_radius_mm < skin_radius_mm - skin_mm - fat_mm,
            f"geometry.bone_radius_mm = {bone_radius_mm} must be less than the muscle's outer radius "
            f"{skin_radius_mm - skin_mm - fat_mm:g} mm (skin_radius_mm - skin_mm - fat_mm)")
    require(chamber_height_mm + 2 * seam_mm < 2 * math.pi * skin_radius_mm,
            f"geometry.chamber_height_mm = {chamber_height_mm} with two seams of {seam_mm} mm must be less than the "
            f"leg's circumference ({2 * math.pi * skin_radius_mm:.1f} mm): the strap closes the ring")


def _dims(d: dict[str, Any]) -> dict[str, Any]:
    """The dimensions with validate_leg's defaults filled in."""
    defaults = {k: p.default for k, p in inspect.signature(validate_leg).parameters.items()}
    return {**defaults, **d}


def chamber_centres(model: str, chambers: int, width: float, gap: float) -> list[float]:
    n = 1 if model == "single" else chambers
    return [(k - 0.5 * (n - 1)) * (width + gap) for k in range(n)]


def radii(**dims: Any) -> list[float]:
    """The radial grid planes, inward to outward (mm): bone, fat, skin, the skin surface R, the
    cuff's inner face R_c = R + medium, then R_c + top, + base (the strap's outer face),
    + top + depth, + top + depth + base."""
    d = _dims(dims)
    R = d["skin_radius_mm"]
    Rc = R + d["medium_mm"]
    cuff = {Rc, Rc + d["top_mm"], Rc + d["base_mm"], Rc + d["top_mm"] + d["depth_mm"],
            Rc + d["top_mm"] + d["depth_mm"] + d["base_mm"]}
    return [d["bone_radius_mm"], R - d["skin_mm"] - d["fat_mm"], R - d["skin_mm"], R, *sorted(cuff)]


def x_extent(**dims: Any) -> tuple[float, float]:
    """The meshed range along the limb: the cuff's (x0, x1); the leg's adds margin_mm each end (B)."""
    d = _dims(dims)
    if d["model"] == "single":
        return 0.0, (d["chamber_width_mm"] + d["gap_mm"]) / 2
    n, W, g = d["chambers"], d["chamber_width_mm"], d["gap_mm"]
    half = (n * W + (n - 1) * g) / 2
    return -half, half


def wrap(X: np.ndarray, skin_radius_mm: float) -> np.ndarray:
    """Grid points (x, s, r), shape (n, 3), onto the cylinder: (x, r sin(s/R), r cos(s/R))."""
    x, s, r = X[:, 0], X[:, 1], X[:, 2]
    th = s / skin_radius_mm
    return np.column_stack([x, r * np.sin(th), r * np.cos(th)])


def build_leg(*, mesh_size_mm: float = 8.0, refine: int = 1, cell: str = "tetrahedron", **dims: Any) -> Tags:
    """Grid boxes in (x, s, r), fragmented (``geometry.grid.grid_boxes``; tetrahedra only), meshed
    transfinitely, tagged; wrapped after meshing (``map_leg``)."""
    import gmsh

    d = _dims(dims)
    W, H, w, g = d["chamber_width_mm"], d["chamber_height_mm"], d["wall_mm"], d["gap_mm"]
    top, depth, base = d["top_mm"], d["depth_mm"], d["base_mm"]
    R = d["skin_radius_mm"]
    Rc = R + d["medium_mm"]
    single = d["model"] == "single"
    centres = chamber_centres(d["model"], d["chambers"], W, g)
    rs = radii(**d)
    cuff_x0, cuff_x1 = x_extent(**d)
    x_lo, x_hi = (cuff_x0, cuff_x1) if single else (cuff_x0 - d["margin_mm"], cuff_x1 + d["margin_mm"])
    s_seam, s_max = H / 2 + d["seam_mm"], math.pi * R

    xs = {x_lo, x_hi, cuff_x0, cuff_x1} | {c + e for c in centres for e in (-W / 2, -W / 2 + w, W / 2 - w, W / 2)}
    xs = sorted(x for x in xs if x_lo - 1e-9 <= x <= x_hi + 1e-9)
    ss = [0.0, H / 2 - w, H / 2, s_seam, s_max]

    def chamber_of(x: float) -> int | None:
        return next((k for k, c in enumerate(centres) if abs(x - c) < W / 2), None)

    def cuff(x: float, s: float, rr: float) -> str | None:
        """The cuff's part at (x, s) and rr = r - R_c from its inner face, 'air', or None."""
        if not cuff_x0 < x < cuff_x1 or rr >= top + depth + base:
            return None
        if s > s_seam:  # the strap, on the skin
            return "base" if rr < base else None
        if s > H / 2:  # the seam
            return "base"
        k = chamber_of(x)
        if k is None:  # a gap between chambers: the base spans it at its outer radius
            return "base" if rr > top + depth else None
        if rr < top:
            return "top"
        if rr < top + depth:
            return "air" if abs(x - centres[k]) < W / 2 - w and s < H / 2 - w else "wall"
        return "base"

    def kind(x: float, s: float, r: float) -> str | None:
        """Region at a grid point, 'air', or None (outside the solid)."""
        if not (x_lo < x < x_hi and 0 < s < s_max and rs[0] < r < rs[-1]):
            return None
        for name, r1 in zip(TISSUE, rs[1:4]):
            if r < r1:
                return name
        if r < Rc:  # the contact medium, wherever the cuff lies on it
            return "medium" if cuff(x, s, 0.0) not in (None, "air") else None
        return cuff(x, s, r - Rc)

    cells = []
    for xa, xb in zip(xs, xs[1:]):
        for sa, sb in zip(ss, ss[1:]):
            for ra, rb in zip(rs, rs[1:]):
                region = kind(0.5 * (xa + xb), 0.5 * (sa + sb), 0.5 * (ra + rb))
                if region not in (None, "air"):
                    cells.append((region, (xa, sa, ra, xb, sb, rb)))
    volumes = grid_boxes(cells, cell)

    # Divisions: along the limb and around it by the mesh size; through the radius by
    # thickness_size_mm in the cuff, the medium, the skin and the fat (default one element each:
    # P2 carries the bending), by tissue_size_mm through the muscle.
    def division(dx: float, ds: float, dr: float, box: tuple[float, ...]) -> tuple[float, float]:
        if dr >= max(dx, ds):
            return dr, d["tissue_size_mm"] if box[2] < rs[1] - 1e-9 else d["thickness_size_mm"]
        return max(dx, ds), mesh_size_mm

    n_cells = transfinite(division, refine)

    facets: dict[str, list[int]] = {}

    def tag(name: str, s: int) -> None:
        facets.setdefault(name, []).append(s)

    tol = 1e-6 * R
    for _, surf in gmsh.model.getEntities(2):
        xa, sa, ra, xb, sb, rb = gmsh.model.getBoundingBox(2, surf)
        c = [0.5 * (xa + xb), 0.5 * (sa + sb), 0.5 * (ra + rb)]
        axis = min(range(3), key=lambda i: (xb - xa, sb - sa, rb - ra)[i])
        eps = 1e-3 * min(w, d["medium_mm"])
        sides = []
        for sign in (-1, 1):
            p = list(c)
            p[axis] += sign * eps
            sides.append(kind(*p))
        k = chamber_of(c[0])
        if "air" in sides:
            tag("cavity" + ("" if single else f"_{k + 1}"), surf)
        elif sides == ["skin", "medium"]:  # the skin's pressure: under a chamber, or under the rest
            under = k is not None and c[1] < H / 2
            tag(("skin_contact" + ("" if single else f"_{k + 1}")) if under else "skin_strap", surf)
        elif None not in sides:
            continue  # inside the solid
        elif axis == 2 and abs(c[2] - rs[0]) < tol:
            tag("bone", surf)
        elif axis == 1 and (abs(c[1]) < tol or abs(c[1] - s_max) < tol):
            tag("sym_y", surf)  # s = 0 or s = pi R: both on the plane Y = 0
        elif axis == 0 and single and abs(c[0]) < tol:
            tag("sym_x", surf)
        elif axis == 0 and single and abs(c[0] - x_hi) < tol:
            tag("period", surf)
        elif axis == 0 and not single and abs(abs(c[0]) - x_hi) < tol:
            tag("leg_end", surf)
        elif axis == 2 and abs(c[2] - R) < tol and sides[0] == "skin":
            tag("skin_free", surf)  # skin beside the cuff
        elif axis == 2 and sides == ["base", None]:
            tag("shell", surf)  # the base's outer face
        else:
            tag("free", surf)
    ctags, ftags = physical_groups(volumes, list(REGIONS), facets)
    return Tags(cells=ctags, facets=ftags, cells_expected=n_cells)


def map_leg(gmsh: Any, **dims: Any) -> None:
    """Wrap the meshed flat grid onto the leg (``wrap``), node by node, in the Gmsh model."""
    R = _dims(dims)["skin_radius_mm"]
    tags, coords, _ = gmsh.model.mesh.getNodes()
    X = wrap(np.asarray(coords).reshape(-1, 3), R)
    for t, xyz in zip(tags, X):
        gmsh.model.mesh.setNode(int(t), xyz.tolist(), [])


def names_leg(*, model: str = "single", chambers: int = 6, **_: object) -> TagNames:
    """Regions and surfaces ``build_leg`` tags (per chamber k = 1..n for Model B)."""
    if model == "single":
        facets = ["cavity", "skin_contact", "sym_x", "period"]
    else:
        facets = [f"{n}_{k}" for n in ("cavity", "skin_contact") for k in range(1, chambers + 1)] + ["leg_end"]
    facets += ["bone", "sym_y", "skin_strap", "skin_free", "shell", "free"]
    mirror = (("sym_y", "y"),) + ((("sym_x", "x"),) if model == "single" else ())
    return TagNames(cells=REGIONS, facets=tuple(facets), mirror=mirror)


register("leg", validate_leg, build_leg, names_leg, takes_mesh_size=True, map_nodes=map_leg)
