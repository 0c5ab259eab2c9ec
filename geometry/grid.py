"""Shared steps of the structured builders (actuator, cuff): a solid made of axis-aligned grid
boxes, built as one conforming model and meshed transfinitely, so a thin layer gets
exactly the divisions asked for.  Call inside a Gmsh session (rank 0)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

Box = tuple[float, float, float, float, float, float]


def grid_boxes(cells: Iterable[tuple[str, Box]], cell: str = "tetrahedron") -> dict[str, list[int]]:
    """Boxes (region, (x0, y0, z0, x1, y1, z1)) of one rectilinear grid as one conforming model:
    region -> volume tags.  Boxes left out (a cavity) leave their neighbours' faces on the boundary.

    For hexahedral cells, Gmsh's built-in kernel: neighbouring boxes share their corner points,
    edges and faces by construction (each made once, keyed by its corners), with no boolean
    operation.  OpenCASCADE's fragment of the same boxes took 1.0 s of the free fast's meshing,
    the built-in model 0.06 s (8-10-16 at 6 mm, 342 boxes of cells; docs/fidelity.md).  The boxes
    must be the cells of one grid: a face that is only part of a neighbour's face would not be
    joined to it.  ``tests/test_grid.py`` checks every cell and tagged facet against the fragment's.

    For tetrahedra, the fragment (OpenCASCADE).  Gmsh splits each transfinite box into six
    tetrahedra along diagonals that follow the corner orders of the volume and of its faces.  On
    the built-in model they are not the fragment's (measured on the actuator: with Gmsh's own
    corners other tetrahedra; with each box's corners given in the order of OpenCASCADE's box,
    the same tetrahedra, but the cavity's surface triangles then were not their faces).  The
    tetrahedral scenes (the block's presets, the cuff, ``fast_tet``) keep the fragment, so their
    meshes, and the references and records measured on them, stay cell for cell the same."""
    return _shared_boxes(list(cells)) if cell == "hexahedron" else _fragmented_boxes(list(cells))


def _fragmented_boxes(cells: list[tuple[str, Box]]) -> dict[str, list[int]]:
    """OpenCASCADE boxes, fragmented into one conforming model."""
    import gmsh

    occ = gmsh.model.occ
    boxes = [(3, occ.addBox(x0, y0, z0, x1 - x0, y1 - y0, z1 - z0)) for _, (x0, y0, z0, x1, y1, z1) in cells]
    _, mapping = occ.fragment(boxes, [])
    occ.synchronize()
    volumes: dict[str, list[int]] = {}
    for (region, _), children in zip(cells, mapping):
        volumes.setdefault(region, []).extend(child for _, child in children)
    return volumes


def _shared_boxes(cells: list[tuple[str, Box]]) -> dict[str, list[int]]:
    """Built-in-kernel boxes whose corner points, edges and faces are made once and shared."""
    import gmsh

    geo = gmsh.model.geo
    points: dict[tuple[float, float, float], int] = {}
    lines: dict[tuple[int, int], int] = {}
    faces: dict[frozenset[int], int] = {}

    def point(xyz: tuple[float, float, float]) -> int:
        if xyz not in points:
            points[xyz] = geo.addPoint(*xyz)
        return points[xyz]

    def line(a: int, b: int) -> int:  # signed: negative when the stored line runs b -> a
        if (b, a) in lines:
            return -lines[(b, a)]
        if (a, b) not in lines:
            lines[(a, b)] = geo.addLine(a, b)
        return lines[(a, b)]

    def face(corners: tuple[int, int, int, int]) -> int:  # corners in cyclic order
        key = frozenset(corners)
        if key not in faces:
            loop = geo.addCurveLoop([line(a, b) for a, b in zip(corners, corners[1:] + corners[:1])])
            faces[key] = geo.addPlaneSurface([loop])
        return faces[key]

    volumes: dict[str, list[int]] = {}
    for region, (x0, y0, z0, x1, y1, z1) in cells:
        c = {(i, j, k): point((x, y, z)) for i, x in enumerate((x0, x1)) for j, y in enumerate((y0, y1))
             for k, z in enumerate((z0, z1))}
        sides = [face((c[i, 0, 0], c[i, 1, 0], c[i, 1, 1], c[i, 0, 1])) for i in (0, 1)]
        sides += [face((c[0, j, 0], c[0, j, 1], c[1, j, 1], c[1, j, 0])) for j in (0, 1)]
        sides += [face((c[0, 0, k], c[1, 0, k], c[1, 1, k], c[0, 1, k])) for k in (0, 1)]
        volumes.setdefault(region, []).append(geo.addVolume([geo.addSurfaceLoop(sides)]))
    geo.synchronize()
    return volumes


def divisions(length_mm: float, size_mm: float) -> int:
    """Elements of a grid interval at target size h: floor(L / h) + 1, each strictly shorter than
    h, so an interval of exactly k h gets k + 1 (a 1 mm zone at h = 1 mm two, an 8 mm span at
    4 mm three).  Every grid measured here was built so: the rule was ceil(L / h) on Gmsh's
    bounding boxes, which Gmsh 4.8 pads by 1e-7 mm on each side, so the exact multiples rounded
    up.  Written out, it no longer depends on that padding (``length_mm`` may carry it: the
    1e-6 tolerance keeps an exact multiple at k + 1 and the padding below it)."""
    return int(math.floor(length_mm / size_mm + 1e-6)) + 1


def transfinite(division: Callable[[float, float, float, Box], tuple[float, ...]], refine: int = 1) -> int:
    """Every curve is one grid interval along one axis: ``division(dx, dy, dz, box)`` of its
    extents and bounding box (a volume's box when counting its cells) gives (length, target
    size) or (length, target size, times); the curve gets refine * times * divisions(length, size)
    elements, so ``refine`` = 2, 3, ... are nested uniform refinements of the refine = 1 grid that
    divide the thin layers too (a smaller size alone leaves a layer thinner than it one element),
    and ``times`` refines one part of the grid alone, nested too.  Returns the number of tetrahedra
    the 3D mesh will have (six per hexahedron: every volume is a grid box whose three edge
    directions are divided the same way), known before meshing."""
    import gmsh

    def n(dx: float, dy: float, dz: float, box: Box) -> int:
        length, h, *times = division(dx, dy, dz, box)
        return refine * (int(times[0]) if times else 1) * divisions(length, h)

    for _, c in gmsh.model.getEntities(1):
        box = gmsh.model.getBoundingBox(1, c)
        x0, y0, z0, x1, y1, z1 = box
        gmsh.model.mesh.setTransfiniteCurve(c, n(x1 - x0, y1 - y0, z1 - z0, box) + 1)
    for _, s in gmsh.model.getEntities(2):
        gmsh.model.mesh.setTransfiniteSurface(s)
    cells = 0
    for _, v in gmsh.model.getEntities(3):
        gmsh.model.mesh.setTransfiniteVolume(v)
        box = gmsh.model.getBoundingBox(3, v)
        x0, y0, z0, x1, y1, z1 = box
        cells += 6 * n(x1 - x0, 0, 0, box) * n(0, y1 - y0, 0, box) * n(0, 0, z1 - z0, box)
    return cells


def physical_groups(volumes: dict[str, list[int]], order: list[str],
                    facets: dict[str, list[int]]) -> tuple[dict[str, int], dict[str, int]]:
    """Named physical groups: volumes in ``order`` tagged 1, 2, ...; non-empty facet groups 100, 101, ..."""
    import gmsh

    ctags, ftags = {}, {}
    for i, name in enumerate(order):
        ctags[name] = gmsh.model.addPhysicalGroup(3, volumes[name], i + 1)
        gmsh.model.setPhysicalName(3, ctags[name], name)
    for i, (name, ents) in enumerate((k, v) for k, v in facets.items() if v):
        ftags[name] = gmsh.model.addPhysicalGroup(2, ents, 100 + i)
        gmsh.model.setPhysicalName(2, ftags[name], name)
    return ctags, ftags


def outer_faces(volumes: dict[str, list[int]]) -> list[int]:
    """The boundary surfaces of the union of all volumes."""
    import gmsh

    all_vols = [(3, v) for vs in volumes.values() for v in vs]
    return [s for _, s in gmsh.model.getBoundary(all_vols, combined=True, oriented=False)]
