"""Fiber-reinforced bending actuator (Sun et al. 2022 profiles "wc-wf-wo").

Axis along x: the bending segment over x in [0, length] (Sun et al. 2022: 60 mm), optionally
behind it the fixation segment [-fixation, 0] that the fixture clamps on its outer surface, the
tip over [length, length + cap] (10 mm, fabric-rolled and closed by a silicone block) and, for
the force tests, the 3D-printed cube beyond it (``cube_mm``).  Cross-section in (y, z): y up
from the bottom face, z across, channel centred at y_c = wo/2, z = 0:

    channel      |y - y_c|, |z| < wc/2                        (a cavity: not meshed)
    inner        silicone between the channel and wf/2 - fiber_layer
    fiber        the fiber layer just inside the fiber-wall square wf (thickness fiber_layer)
    outer        silicone between wf/2 and wo/2, except the SCL
    scl          the bottom slab y < scl_thickness, full width
    cap          the tip x > length and the cube (stiff: modelled as one stiff solid)

Every interface is a grid line, so the solid is a union of boxes, built into one conforming
model (``geometry.grid.grid_boxes``: OpenCASCADE's fragment for tetrahedra, Gmsh's built-in
kernel for hexahedra) and meshed transfinitely (structured tets, six per hex cell, or the hex
cells themselves): the thin
layers get exactly the divisions asked for, and elements along the axis may be longer than
across it (``axial_size_factor``), which keeps a P2 beam-like mesh cheap.  With ``half`` the
model is cut on its mid-plane z = 0, the plane of bending.

Graded zones.  Two section planes carry a stress singularity: the clamp at x = 0 (a clamped face
meeting free and pressurized surfaces at right angles) and the junction at x = length between the
silicone and the stiff tip (a bimaterial corner, 100x).  Uniform refinement converges there at the
singularity's rate (the likely cause of the observed order 1.15), and the axial element size at
those two planes sets most of p180's discretization error (measured: docs/fidelity.md, "Graded
zones").  ``root_zone_mm`` and ``tip_zone_mm`` cut the first and the
last millimetres of the bending segment into their own boxes, meshed along the axis at
``zone_size_factor`` x mesh_size instead of ``axial_size_factor`` x mesh_size; ``refine`` divides
them too, so the graded grids stay nested.

Refining one part of the grid.  ``refine_parts`` multiplies the divisions of one part alone, so
that each part's share of the discretization error can be measured at its own nested levels
(studies/term_orders.py): "axial" (the axial intervals outside the graded zones), "zones" (the
zones' axial intervals), "layers" (the section's thin layers through their thickness: the SCL,
the fiber layers and the inner walls) and "spans" (the section's other intervals: the outer walls
and the width of the channel's walls).  ``{"layers": 2}`` splits every thin layer in two through
its thickness and leaves every other interval as it is.
"""

from __future__ import annotations

import math

from .errors import require
from .gmsh_io import TagNames, Tags, register
from .grid import grid_boxes, outer_faces, physical_groups, transfinite

# the parts of the grid ``refine_parts`` refines alone (the module's docstring)
PARTS = ("axial", "zones", "layers", "spans")


def validate_actuator(*, wc_mm: float = 8.0, wf_mm: float = 10.0, wo_mm: float = 16.0, length_mm: float = 60.0,
                      cap_mm: float = 10.0, scl_thickness_mm: float = 1.0, fiber_layer_mm: float = 0.2,
                      fixation_mm: float = 0.0, cube_mm: float = 0.0,
                      half: bool = True, axial_size_factor: float = 2.5, root_zone_mm: float = 0.0,
                      tip_zone_mm: float = 0.0, zone_size_factor: float = 1.0,
                      refine_parts: dict[str, int] | None = None) -> None:
    for name, v in (("root_zone_mm", root_zone_mm), ("tip_zone_mm", tip_zone_mm),
                    ("zone_size_factor", zone_size_factor),
                    ("wc_mm", wc_mm), ("wf_mm", wf_mm), ("wo_mm", wo_mm), ("length_mm", length_mm),
                    ("cap_mm", cap_mm), ("fiber_layer_mm", fiber_layer_mm), ("scl_thickness_mm", scl_thickness_mm),
                    ("fixation_mm", fixation_mm), ("cube_mm", cube_mm), ("axial_size_factor", axial_size_factor)):
        require(math.isfinite(v), f"geometry.{name} = {v} must be a finite number")
    require(wc_mm > 0, f"geometry.wc_mm = {wc_mm} must be positive")
    require(wf_mm > wc_mm, f"geometry.wf_mm = {wf_mm} must exceed wc_mm = {wc_mm}")
    require(wo_mm > wf_mm, f"geometry.wo_mm = {wo_mm} must exceed wf_mm = {wf_mm}")
    require(fiber_layer_mm > 0, f"geometry.fiber_layer_mm = {fiber_layer_mm} must be positive")
    require(wf_mm - 2 * fiber_layer_mm > wc_mm,
            f"geometry.fiber_layer_mm = {fiber_layer_mm} does not fit between the channel and the fiber wall "
            f"(must be below (wf_mm - wc_mm) / 2 = {(wf_mm - wc_mm) / 2} mm)")
    require(0 < scl_thickness_mm <= (wo_mm - wf_mm) / 2,
            f"geometry.scl_thickness_mm = {scl_thickness_mm} must be in (0, {(wo_mm - wf_mm) / 2}] mm "
            "(the bottom wall outside the fiber wall)")
    require(length_mm > 0, f"geometry.length_mm = {length_mm} must be positive")
    require(cap_mm > 0, f"geometry.cap_mm = {cap_mm} must be positive")
    require(fixation_mm >= 0, f"geometry.fixation_mm = {fixation_mm} must not be negative")
    require(cube_mm >= 0, f"geometry.cube_mm = {cube_mm} must not be negative")
    require(axial_size_factor >= 1, f"geometry.axial_size_factor = {axial_size_factor} must be >= 1")
    require(root_zone_mm >= 0, f"geometry.root_zone_mm = {root_zone_mm} must not be negative")
    require(tip_zone_mm >= 0, f"geometry.tip_zone_mm = {tip_zone_mm} must not be negative")
    require(root_zone_mm + tip_zone_mm < length_mm,
            f"geometry.root_zone_mm + tip_zone_mm = {root_zone_mm + tip_zone_mm} must be below length_mm = {length_mm}")
    require(0 < zone_size_factor <= axial_size_factor,
            f"geometry.zone_size_factor = {zone_size_factor} must be in (0, axial_size_factor = {axial_size_factor}]")
    require(isinstance(refine_parts, dict) or refine_parts is None,
            f"geometry.refine_parts = {refine_parts!r} must be a table of part = times")
    for part, times in (refine_parts or {}).items():
        require(part in PARTS, f"geometry.refine_parts.{part}: no such part (one of {', '.join(PARTS)})")
        require(isinstance(times, int) and not isinstance(times, bool) and times >= 1,
                f"geometry.refine_parts.{part} = {times!r} must be an integer >= 1")


def region_of(y: float, z: float, tip: bool, wc: float, wf: float, wo: float, ts: float, tf: float) -> str:
    """Region of a cross-section point (cell centre)."""
    yc = wo / 2
    r = max(abs(y - yc), abs(z))  # the square 'radius'
    if tip:
        return "cap"
    if r < wc / 2:
        return "channel"
    if y < ts:
        return "scl"
    if r < wf / 2 - tf:
        return "inner"
    if r < wf / 2:
        return "fiber"
    return "outer"


def build_actuator(*, wc_mm: float = 8.0, wf_mm: float = 10.0, wo_mm: float = 16.0, length_mm: float = 60.0,
                   cap_mm: float = 10.0, scl_thickness_mm: float = 1.0, fiber_layer_mm: float = 0.2,
                   fixation_mm: float = 0.0, cube_mm: float = 0.0,
                   half: bool = True, axial_size_factor: float = 2.5, root_zone_mm: float = 0.0,
                   tip_zone_mm: float = 0.0, zone_size_factor: float = 1.0, mesh_size_mm: float = 1.0,
                   refine: int = 1, refine_parts: dict[str, int] | None = None, cell: str = "tetrahedron") -> Tags:
    """Boxes of the cross-section grid x {fixation, bending segment, tip, cube}, one conforming model, tagged.

    Along x: the fixation segment [-fixation_mm, 0] (same section, clamped on its outer surface by
    the scene), the bending segment [0, length_mm], the tip [length_mm, length_mm + cap_mm] and the
    force-test cube beyond it (``cube_mm``, 0 for none).  The channel runs through the fixation and
    the bending segments; it ends at the tip, whose inner face carries the pressure's end force.
    The tip and the cube form the region "cap"; the end face is "tip".
    """
    import gmsh

    yc, L, Lt = wo_mm / 2, length_mm, length_mm + cap_mm
    x_end = Lt + cube_mm
    ys = sorted({0.0, scl_thickness_mm, yc - wf_mm / 2, yc - wf_mm / 2 + fiber_layer_mm, yc - wc_mm / 2,
                 yc + wc_mm / 2, yc + wf_mm / 2 - fiber_layer_mm, yc + wf_mm / 2, wo_mm})
    zpos = [wc_mm / 2, wf_mm / 2 - fiber_layer_mm, wf_mm / 2, wo_mm / 2]
    zs = sorted({0.0, *zpos} if half else {*zpos, *(-z for z in zpos)})
    segments = [(-fixation_mm, 0.0, False)] if fixation_mm > 0 else []
    # the graded zones at the clamp and at the tip: their own boxes, meshed finer along the axis
    cuts = [0.0, *([root_zone_mm] if root_zone_mm > 0 else []), *([L - tip_zone_mm] if tip_zone_mm > 0 else []), L]
    segments += [(a, b, False) for a, b in zip(cuts, cuts[1:])] + [(L, x_end, True)]
    cells = []
    for x0, x1, tip in segments:
        for y0, y1 in zip(ys, ys[1:]):
            for z0, z1 in zip(zs, zs[1:]):
                kind = region_of(0.5 * (y0 + y1), 0.5 * (z0 + z1), tip, wc_mm, wf_mm, wo_mm, scl_thickness_mm,
                                 fiber_layer_mm)
                cells.append((kind, (x0, y0, z0, x1, y1, z1)))
    # The channel is the cavity: its boxes are left out.
    volumes = grid_boxes(((kind, box) for kind, box in cells if kind != "channel"), cell)

    # Structured divisions: axial curves by the axial size, cross-section ones by the mesh size.
    h_cross, h_axial, h_zone = mesh_size_mm, axial_size_factor * mesh_size_mm, zone_size_factor * mesh_size_mm

    tol = 1e-6 * wo_mm  # Gmsh pads bounding boxes by 1e-7

    def in_zone(box) -> bool:  # a box of a graded zone (the fixation segment and the tip are not)
        x0, x1 = box[0], box[3]
        root = root_zone_mm > 0 and x0 >= -tol and x1 <= root_zone_mm + tol
        return root or (tip_zone_mm > 0 and x0 >= L - tip_zone_mm - tol and x1 <= L + tol)

    # the section's thin layers, as (lo, hi) intervals of y and of z: the SCL, the fiber layers and
    # the inner walls (the intervals between the fiber wall's inner face and the channel)
    y_in, y_out = (yc - wf_mm / 2, yc - wf_mm / 2 + fiber_layer_mm), (yc + wf_mm / 2 - fiber_layer_mm, yc + wf_mm / 2)
    layers_y = [(0.0, scl_thickness_mm), y_in, (y_in[1], yc - wc_mm / 2), (yc + wc_mm / 2, y_out[0]), y_out]
    layers_z = [(wc_mm / 2, wf_mm / 2 - fiber_layer_mm), (wf_mm / 2 - fiber_layer_mm, wf_mm / 2)]
    layers_z += [] if half else [(-b, -a) for a, b in layers_z]
    times = {part: 1 for part in PARTS} | (refine_parts or {})

    def part_of(dx: float, dy: float, dz: float, box) -> str:
        if dx > max(dy, dz):
            return "zones" if in_zone(box) else "axial"
        lo, hi, layers = (box[1], box[4], layers_y) if dy > dz else (box[2], box[5], layers_z)
        return "layers" if any(abs(lo - a) < tol and abs(hi - b) < tol for a, b in layers) else "spans"

    def division(dx: float, dy: float, dz: float, box) -> tuple[float, float, int]:
        part = part_of(dx, dy, dz, box)
        size = {"zones": h_zone, "axial": h_axial}.get(part, h_cross)
        return (max(dx, dy, dz), size, times[part])

    n_cells = transfinite(division, refine)

    facets: dict[str, list[int]] = {k: [] for k in ("cavity", "base", "tip", "bottom", "tip_bottom", "top", "side",
                                                     "sym", "fixation")}
    for s in outer_faces(volumes):
        x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(2, s)
        cx, cy, cz = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (z0 + z1)
        outside = (abs(y1 - y0) < tol and (abs(cy) < tol or abs(cy - wo_mm) < tol)) or \
            (abs(z1 - z0) < tol and abs(abs(cz) - wo_mm / 2) < tol)
        if abs(x1 - x0) < tol and abs(cx + fixation_mm) < tol:
            facets["base"].append(s)
        elif abs(x1 - x0) < tol and abs(cx - x_end) < tol:
            facets["tip"].append(s)
        elif half and abs(z1 - z0) < tol and abs(cz) < tol:
            facets["sym"].append(s)
        elif outside and cx < 0:
            facets["fixation"].append(s)  # the clamped outer surface of the fixation segment
        elif abs(y1 - y0) < tol and abs(cy) < tol:
            facets["tip_bottom" if cx > L else "bottom"].append(s)
        elif abs(y1 - y0) < tol and abs(cy - wo_mm) < tol:
            facets["top"].append(s)
        elif abs(z1 - z0) < tol and abs(abs(cz) - wo_mm / 2) < tol:
            facets["side"].append(s)
        else:
            facets["cavity"].append(s)  # every other outer face bounds the channel
    ctags, ftags = physical_groups(volumes, ["inner", "fiber", "outer", "scl", "cap"], facets)
    lines = {"tip_nose_bottom": {"x": x_end, "y": 0.0}, "neutral_line": {"y": 0.0, "z": 0.0}}
    return Tags(cells=ctags, facets=ftags, lines=lines, cells_expected=n_cells)


def names_actuator(*, half: bool = True, fixation_mm: float = 0.0, **_: object) -> TagNames:
    """The regions, surfaces and lines ``build_actuator`` tags (only non-empty surfaces are)."""
    facets = ["cavity", "base", "tip", "bottom", "tip_bottom", "top", "side"]
    facets += ["sym"] * half + ["fixation"] * (fixation_mm > 0)
    return TagNames(cells=("inner", "fiber", "outer", "scl", "cap"), facets=tuple(facets),
                    lines=("tip_nose_bottom", "neutral_line"), mirror=(("sym", "z"),) if half else ())


register("actuator", validate_actuator, build_actuator, names_actuator, takes_mesh_size=True)
