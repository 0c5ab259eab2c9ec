"""Shared steps of the structured builders (actuator, cuff): a solid made of axis-aligned grid
boxes, fragmented into one conforming model and meshed transfinitely, so a thin layer gets
exactly the divisions asked for.  Call inside a Gmsh session (rank 0)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

Box = tuple[float, float, float, float, float, float]


def fragment_boxes(cells: Iterable[tuple[str, Box]]) -> dict[str, list[int]]:
    """Boxes (region, (x0, y0, z0, x1, y1, z1)) fragmented together: region -> volume tags."""
    import gmsh

    occ = gmsh.model.occ
    boxes, kinds = [], []
    for region, (x0, y0, z0, x1, y1, z1) in cells:
        boxes.append((3, occ.addBox(x0, y0, z0, x1 - x0, y1 - y0, z1 - z0)))
        kinds.append(region)
    _, mapping = occ.fragment(boxes, [])
    occ.synchronize()
    volumes: dict[str, list[int]] = {}
    for region, children in zip(kinds, mapping):
        for _, child in children:
            volumes.setdefault(region, []).append(child)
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
