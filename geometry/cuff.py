"""Lower-limb compression cuff (Bakeri et al., Appl. Sci. 2023): one chamber, Model A, Model B.

Flat cuff, x across the chambers, y along a chamber's height (the leg's axis once wrapped),
z through the thickness, z = 0 on the face that lies on the textile shell.  Every chamber is
a box of ``chamber_width_mm`` x ``chamber_height_mm`` centred at x_k = (k - (n-1)/2) pitch,
y = 0, with pitch = width + gap.  Through the thickness:

    base    z in [0, base_mm]                   the non-extensible bottom layer (fabric inside),
                                                one sheet under every chamber and every gap
    wall    z in [base, base + depth]           the side walls, ``wall_mm`` thick, around the air
    top     z in [base + depth, ... + top_mm]   the inflatable layer that faces the leg

The air (not meshed) is each chamber's interior in the wall layer.  Model A joins neighbouring
chambers by a channel of width ``channel_width_mm`` (height = depth, walls and roof as the
chamber's) across every gap at y = 0, so its six chambers form one cavity; Model B has six
separate cavities (one inlet each).  The 6 mm inlets themselves are not modelled: a hole of
that size in a 65 x 190 mm wall carries no load.

Like the actuator, the solid is a union of grid boxes, one conforming model
(``geometry.grid.grid_boxes``), meshed transfinitely (structured tets, or hexahedra): a thin
layer gets exactly the divisions asked for.  ``symmetry = "quarter"``
keeps x >= 0, y >= 0 (the planes x = 0 and y = 0 are symmetry planes of every model with an
even number of chambers or one chamber).  ``periodic`` (single chamber only) adds half a gap of
base on each side and tags its end faces ``period``: with u_x = 0 there, it is one inner
chamber of an endless row, the reduced model of the cuff's inner chambers.
"""

from __future__ import annotations

from .errors import require
from .gmsh_io import TagNames, Tags, register
from .grid import grid_boxes, outer_faces, physical_groups, transfinite

MODELS = ("single", "A", "B")


def validate_cuff(*, model: str = "single", chambers: int = 6, chamber_width_mm: float = 65.0,
                  chamber_height_mm: float = 190.0, gap_mm: float = 10.0, wall_mm: float = 1.0,
                  base_mm: float = 3.0, depth_mm: float = 3.0, top_mm: float = 1.0, channel_width_mm: float = 6.0,
                  symmetry: str = "quarter", thickness_size_mm: float = 3.0, periodic: bool = False) -> None:
    require(model in MODELS, f"geometry.model = '{model}' must be one of {', '.join(MODELS)}")
    require(isinstance(chambers, int) and chambers >= 1, f"geometry.chambers = {chambers} must be a positive integer")
    for name, v in (("chamber_width_mm", chamber_width_mm), ("chamber_height_mm", chamber_height_mm),
                    ("wall_mm", wall_mm), ("base_mm", base_mm), ("depth_mm", depth_mm), ("top_mm", top_mm),
                    ("thickness_size_mm", thickness_size_mm)):
        require(v > 0, f"geometry.{name} = {v} must be positive")
    require(gap_mm > 0 or model == "single", f"geometry.gap_mm = {gap_mm} must be positive")
    require(2 * wall_mm < min(chamber_width_mm, chamber_height_mm),
            f"geometry.wall_mm = {wall_mm}: two walls do not fit in a {chamber_width_mm} x {chamber_height_mm} mm "
            "chamber")
    if model == "A":
        require(0 < channel_width_mm and channel_width_mm + 2 * wall_mm < chamber_height_mm - 2 * wall_mm,
                f"geometry.channel_width_mm = {channel_width_mm} must be positive and fit inside the chamber "
                f"height ({chamber_height_mm - 4 * wall_mm} mm with its walls)")
    require(not periodic or model == "single", f"geometry.periodic applies to model 'single', not '{model}'")
    require(symmetry in ("quarter", "none"), f"geometry.symmetry = '{symmetry}' must be 'quarter' or 'none'")
    n = 1 if model == "single" else chambers
    require(symmetry == "none" or n % 2 == 0 or n == 1,
            f"geometry.symmetry = 'quarter' needs one chamber or an even number of chambers (got {n})")


def chamber_centres(model: str, chambers: int, width: float, gap: float) -> list[float]:
    n = 1 if model == "single" else chambers
    pitch = width + gap
    return [(k - 0.5 * (n - 1)) * pitch for k in range(n)]


def cavity_volume_mm3(*, model: str = "single", chambers: int = 6, chamber_width_mm: float = 65.0,
                      chamber_height_mm: float = 190.0, gap_mm: float = 10.0, wall_mm: float = 1.0,
                      depth_mm: float = 3.0, channel_width_mm: float = 6.0, **_: object) -> float:
    """Enclosed air of the whole (unreduced) device in the reference configuration, by hand:
    chambers (inner box) plus, for Model A, the channels through the gaps and the walls."""
    n = 1 if model == "single" else chambers
    v = n * (chamber_width_mm - 2 * wall_mm) * (chamber_height_mm - 2 * wall_mm) * depth_mm
    if model == "A":
        v += (n - 1) * channel_width_mm * (gap_mm + 2 * wall_mm) * depth_mm
    return v


def build_cuff(*, model: str = "single", chambers: int = 6, chamber_width_mm: float = 65.0,
               chamber_height_mm: float = 190.0, gap_mm: float = 10.0, wall_mm: float = 1.0, base_mm: float = 3.0,
               depth_mm: float = 3.0, top_mm: float = 1.0, channel_width_mm: float = 6.0,
               symmetry: str = "quarter", thickness_size_mm: float = 3.0, periodic: bool = False,
               mesh_size_mm: float = 4.0, refine: int = 1, cell: str = "tetrahedron") -> Tags:
    """Grid boxes of the solid cells, one conforming model, meshed transfinitely and tagged."""
    import gmsh

    W, H, w = chamber_width_mm, chamber_height_mm, wall_mm
    cw = channel_width_mm if model == "A" else 0.0
    centres = chamber_centres(model, chambers, W, gap_mm)
    z1, z2, z3 = base_mm, base_mm + depth_mm, base_mm + depth_mm + top_mm
    quarter = symmetry == "quarter"

    xs = {c + s for c in centres for s in (-W / 2, -W / 2 + w, W / 2 - w, W / 2)}
    if periodic:  # one chamber of an endless row: half a gap of base on each side
        xs |= {-(W + gap_mm) / 2, (W + gap_mm) / 2}
    ys = {-H / 2, -H / 2 + w, H / 2 - w, H / 2} | ({-cw / 2 - w, -cw / 2, cw / 2, cw / 2 + w} if cw else set())
    if quarter:
        xs = {x for x in xs | {0.0} if x >= 0}
        ys = {y for y in ys | {0.0} if y >= 0}
    xs, ys, zs = sorted(xs), sorted(ys), [0.0, z1, z2, z3]

    def chamber_of(x: float) -> int | None:
        return next((k for k, c in enumerate(centres) if abs(x - c) < W / 2), None)

    def kind(x: float, y: float, z: float) -> str | None:
        """Region of a grid cell (its centre), 'air', or None (outside the solid)."""
        k = chamber_of(x)
        in_channel = cw > 0 and abs(y) < cw / 2
        channel_row = cw > 0 and abs(y) < cw / 2 + w
        if z < z1:
            return "base"
        if k is None:  # a gap between two chambers: only the channel of Model A crosses it
            if not channel_row:
                return None
            if z < z2:
                return "air" if in_channel else "wall"
            return "top"
        if z > z2:
            return "top"
        dx = x - centres[k]
        if abs(dx) < W / 2 - w and abs(y) < H / 2 - w:
            return "air"
        # Model A: the side wall opens where a channel leads to the neighbouring chamber.
        neighbour = k + (1 if dx > 0 else -1)
        if in_channel and abs(dx) > W / 2 - w and 0 <= neighbour < len(centres):
            return "air"
        return "wall"

    cells = []
    for xa, xb in zip(xs, xs[1:]):
        for ya, yb in zip(ys, ys[1:]):
            for za, zb in zip(zs, zs[1:]):
                r = kind(0.5 * (xa + xb), 0.5 * (ya + yb), 0.5 * (za + zb))
                if r is not None and r != "air":
                    cells.append((r, (xa, ya, za, xb, yb, zb)))
    volumes = grid_boxes(cells, cell)

    # Structured divisions: in-plane curves by the mesh size, through-thickness ones by
    # thickness_size_mm, each interval floor(L / h) + 1 elements (geometry.grid.divisions): the
    # default 3 mm gives the 1 mm top layer one element and the 3 mm layers two; P2 carries the bending.
    n_cells = transfinite(lambda dx, dy, dz, _box: (dz, thickness_size_mm) if dz >= max(dx, dy)
                          else (max(dx, dy), mesh_size_mm), refine)

    # Facets by what lies on their other side.
    tol = 1e-6 * W
    x_max = max(centres) + W / 2 + (gap_mm / 2 if periodic else 0.0)
    facets: dict[str, list[int]] = {k: [] for k in ("cavity", "edge", "bottom", "top", "free", "sym_x", "sym_y",
                                                     "period")}
    for s in outer_faces(volumes):
        xa, ya, za, xb, yb, zb = gmsh.model.getBoundingBox(2, s)
        c = [0.5 * (xa + xb), 0.5 * (ya + yb), 0.5 * (za + zb)]
        axis = min(range(3), key=lambda i: (xb - xa, yb - ya, zb - za)[i])
        eps = 1e-3 * w
        sides = []
        for sign in (-1, 1):
            p = list(c)
            p[axis] += sign * eps
            sides.append(kind(*p) if (-x_max < p[0] < x_max and -H / 2 < p[1] < H / 2 and 0 < p[2] < z3) else None)
        if "air" in sides:
            facets["cavity"].append(s)
        elif quarter and axis == 0 and abs(c[0]) < tol:
            facets["sym_x"].append(s)
        elif quarter and axis == 1 and abs(c[1]) < tol:
            facets["sym_y"].append(s)
        elif axis == 2 and abs(c[2]) < tol:
            facets["bottom"].append(s)
        elif axis == 2 and abs(c[2] - z3) < tol:
            facets["top"].append(s)  # the face that meets the leg
        elif periodic and axis == 0 and abs(abs(c[0]) - x_max) < tol:
            facets["period"].append(s)  # mid-gap plane of a periodic row of chambers
        elif (axis == 0 and abs(abs(c[0]) - x_max) < tol) or (axis == 1 and abs(abs(c[1]) - H / 2) < tol):
            facets["edge"].append(s)  # the outer perimeter: the paper's fixed support
        else:
            facets["free"].append(s)  # chamber sides facing a gap, the base between chambers
    ctags, ftags = physical_groups(volumes, ["base", "wall", "top"], facets)
    # The top face's line across the chambers at mid-height: the inflation profile.
    return Tags(cells=ctags, facets=ftags, lines={"top_centre_line": {"y": 0.0, "z": z3}}, cells_expected=n_cells)


def names_cuff(*, model: str = "single", chambers: int = 6, symmetry: str = "quarter", periodic: bool = False,
               **_: object) -> TagNames:
    """The regions, surfaces and lines ``build_cuff`` tags: symmetry planes only for a quarter,
    ``period`` only for a periodic chamber, ``free`` (faces towards a gap) only where a gap is."""
    n = 1 if model == "single" else chambers
    facets = ["cavity", "edge", "bottom", "top"]
    facets += ["free"] * (n > 1 or periodic) + ["sym_x", "sym_y"] * (symmetry == "quarter") + ["period"] * periodic
    quarter = symmetry == "quarter"
    return TagNames(cells=("base", "wall", "top"), facets=tuple(facets), lines=("top_centre_line",),
                    mirror=(("sym_x", "x"), ("sym_y", "y")) if quarter else ())


register("cuff", validate_cuff, build_cuff, names_cuff, takes_mesh_size=True)
