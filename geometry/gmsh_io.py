"""Run a Gmsh builder on rank 0 and hand the tagged mesh to dolfinx (or to a file).

A builder is a pair of pure functions of keyword-only dimensions (mm):
``validate(**dims)`` raises GeometryError for dimensions that cannot make the solid and
runs on every rank, ``build(**dims)`` makes the OCC model of the current Gmsh model and
returns the names of its physical groups.  Only rank 0 ever touches Gmsh.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mpi4py import MPI

from .errors import GeometryError


@dataclass(frozen=True)
class Tags:
    """Physical-group names -> integer tags of the volumes and of the boundary facets, and
    named straight lines of the solid ({axis: coordinate} of the two fixed coordinates),
    e.g. an edge on which a scene may constrain a displacement component."""

    cells: dict[str, int]
    facets: dict[str, int]
    lines: dict[str, dict[str, float]] = field(default_factory=dict)
    cells_expected: int = 0  # a structured builder's exact tetrahedron count (6 per grid box), known before meshing


@dataclass(frozen=True)
class TagNames:
    """The names a builder declares for given dimensions, known without Gmsh: a scene's
    references are checked against them before meshing (tests/test_geometry.py checks that
    ``build`` returns exactly these)."""

    cells: tuple[str, ...]
    facets: tuple[str, ...]
    lines: tuple[str, ...] = ()
    # (surface, axis) of every symmetry plane through the origin the model is cut on, normal
    # to that axis: a view mirrors the solid there to show the whole body
    mirror: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Builder:
    name: str
    validate: Callable[..., None]
    build: Callable[..., Tags]
    names: Callable[..., TagNames]
    doc: str = ""
    takes_mesh_size: bool = False  # a structured builder sets its own divisions
    # moves the meshed nodes, map_nodes(gmsh, **dims) (a grid built flat, then wrapped: leg)
    map_nodes: Callable[..., None] | None = None


BUILDERS: dict[str, Builder] = {}


def register(name: str, validate: Callable[..., None], build: Callable[..., Tags], names: Callable[..., TagNames],
             takes_mesh_size: bool = False, map_nodes: Callable[..., None] | None = None) -> Builder:
    b = Builder(name, validate, build, names, (build.__doc__ or "").strip(), takes_mesh_size, map_nodes)
    BUILDERS[name] = b
    return b


def builder(name: str) -> Builder:
    try:
        return BUILDERS[name]
    except KeyError:
        known = ", ".join(sorted(BUILDERS))
        raise GeometryError(f"geometry.builder: unknown builder '{name}' (known: {known})") from None


@contextlib.contextmanager
def gmsh_session(name: str) -> Iterator[Any]:
    import gmsh

    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add(name)
        yield gmsh
    finally:
        gmsh.finalize()


def mesh_options(gmsh: Any, mesh_size_mm: float, order: int) -> None:
    """Uniform target size; a second-order mesh places mid-edge nodes on the CAD surfaces,
    so curved walls (tube, sphere, fillets) are represented to O(h^3)."""
    gmsh.option.setNumber("Mesh.CharacteristicLengthMin", 0.5 * mesh_size_mm)
    gmsh.option.setNumber("Mesh.CharacteristicLengthMax", mesh_size_mm)
    gmsh.option.setNumber("Mesh.Algorithm3D", 1)  # Delaunay: robust on thin layers
    gmsh.option.setNumber("Mesh.ElementOrder", order)
    gmsh.option.setNumber("Mesh.SecondOrderLinear", 0)


# Rank 0's peak memory while Gmsh makes a second-order mesh, per tetrahedron (measured with
# getrusage: 0.50 kB on the structured actuator at 0.4 mm, 460k cells; 0.84 kB on the
# unstructured sphere at 0.6 mm, 82k cells); the solve needs far more per cell than this.
GMSH_BYTES_PER_CELL = 1000
# An unstructured mesh of target size h has about 6 V / h^3 tetrahedra as h -> 0 (measured
# 5.2-6.1 on the tube and sphere; thin features make coarse meshes denser).
UNSTRUCTURED_CELLS_PER_H3 = 6.0


def physical_memory_bytes() -> int:
    import os

    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def expected_cells(tags: Tags, gmsh: Any, mesh_size_mm: float) -> int:
    """The structured builders' exact count, else about 6 V / h^3 from the CAD volume."""
    if tags.cells_expected:
        return tags.cells_expected
    volume = sum(gmsh.model.occ.getMass(3, v) for _, v in gmsh.model.getEntities(3))
    return int(UNSTRUCTURED_CELLS_PER_H3 * volume / mesh_size_mm ** 3)


CELLS = ("tetrahedron", "hexahedron")


def _generate(b: Builder, dims: dict[str, Any], mesh_size_mm: float, order: int, gmsh: Any,
              say: Callable[[str], None] | None = None, refine: int = 1, cell: str = "tetrahedron") -> Tags:
    if b.takes_mesh_size:  # the structured builders: the cell decides how their boxes are joined
        tags = b.build(**dims, mesh_size_mm=mesh_size_mm, refine=refine, cell=cell)
    else:
        tags = b.build(**dims)
    cells = expected_cells(tags, gmsh, mesh_size_mm)
    if cell == "hexahedron":
        # Every volume of a structured builder is a transfinite grid box: with its surfaces
        # recombined into quadrangles, Gmsh meshes it into the grid's hexahedra (one per cell of
        # the grid, not six tetrahedra).
        for _, s in gmsh.model.getEntities(2):
            gmsh.model.mesh.setRecombine(2, s)
        cells //= 6
    need, have = cells * GMSH_BYTES_PER_CELL, physical_memory_bytes()
    if need > 0.5 * have:  # refuse before Gmsh allocates it (and the machine starts to swap)
        raise GeometryError(f"fidelity.mesh_size_mm = {mesh_size_mm}: about {cells:.3g} cells, "
                            f"{need / 2 ** 30:.0f} GiB for Gmsh alone, more than half of this machine's "
                            f"{have / 2 ** 30:.0f} GiB; "
                            "use a larger mesh size")
    mesh_options(gmsh, mesh_size_mm, order)
    with default_signals():
        if say is not None:
            times = f" x{refine} divisions" if refine > 1 else ""
            say(f"meshing '{b.name}' at {mesh_size_mm:g} mm{times}: {'' if tags.cells_expected else 'about '}{cells:,} "
                f"cells, about {need / 2 ** 20:,.0f} MiB for Gmsh")
        gmsh.model.mesh.generate(3)
        if order > 1:
            gmsh.model.mesh.setOrder(order)
        if b.map_nodes is not None:
            b.map_nodes(gmsh, **dims)
    return tags


@contextlib.contextmanager
def default_signals() -> Iterator[None]:
    """SIGINT and SIGTERM end the process at once while Gmsh meshes: a Python handler would
    only run once Gmsh returns (and nothing converged is lost: the run has not started; the
    next run on the same --out removes the stale lock)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.signal(s, signal.SIG_DFL) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)


def _check_tags(b: Builder, dims: dict[str, Any], tags: Tags, gmsh: Any) -> None:
    """Every named group must exist, own elements and be one the builder declares (scenes were
    checked against the declared names): anything else is a builder bug."""
    for dim, group in ((3, tags.cells), (2, tags.facets)):
        for name, tag in group.items():
            ents = gmsh.model.getEntitiesForPhysicalGroup(dim, tag)
            if len(ents) == 0:
                raise GeometryError(f"geometry: physical group '{name}' is empty")
    declared = b.names(**dims)
    for kind, built, names in (("volumes", tags.cells, declared.cells), ("surfaces", tags.facets, declared.facets),
                               ("lines", tags.lines, declared.lines)):
        if set(built) != set(names):
            raise GeometryError(f"geometry '{b.name}': built {kind} {sorted(built)} differ from the declared "
                                f"{sorted(names)} (a builder bug)")


def check_cell(b: Builder, cell: str, order: int) -> None:
    """Hexahedra are the grid boxes of a structured builder, straight-sided."""
    if cell not in CELLS:
        raise GeometryError(f"fidelity.cell = {cell!r}: must be one of {', '.join(CELLS)}")
    if cell == "hexahedron" and not (b.takes_mesh_size and b.map_nodes is None):
        raise GeometryError(f"fidelity.cell = 'hexahedron': geometry '{b.name}' is not a grid of boxes; hexahedra "
                            "are for the structured builders (actuator, cuff)")
    if cell == "hexahedron" and order != 1:
        raise GeometryError(f"fidelity.geometry_order = {order}: hexahedra are straight-sided grid boxes, give 1")


def create_mesh(name: str, dims: dict[str, Any], mesh_size_mm: float, order: int, comm: MPI.Comm = MPI.COMM_WORLD,
                say: Callable[[str], None] | None = None, refine: int = 1, cell: str = "tetrahedron"):
    """Mesh builder ``name`` on rank 0 and distribute it: (mesh, cell_tags, facet_tags, Tags).
    ``say`` (rank 0) hears what is being meshed and its expected size.  ``refine`` multiplies
    every division of a structured builder (nested refinement, thin layers included); ``cell``
    "hexahedron" meshes a structured builder's grid boxes as hexahedra."""
    from dolfinx.io import gmshio

    b = builder(name)
    b.validate(**dims)
    if mesh_size_mm <= 0:
        raise GeometryError(f"fidelity.mesh_size_mm = {mesh_size_mm} must be positive")
    if refine != 1 and not b.takes_mesh_size:
        raise GeometryError(f"fidelity.refine = {refine}: geometry '{name}' is meshed unstructured; refine applies "
                            "to the structured builders (actuator, cuff); give a smaller mesh_size_mm")
    check_cell(b, cell, order)
    tags: Tags | None = None
    error: str | None = None
    # dolfinx partitions the cells with PT-Scotch, whose threads race: with more than one the
    # partition differs from run to run (measured: 8 ranks, the same mesh, three runs, three
    # partitions; BDDC took 33-70 FGMRES iterations per Newton iteration on the same tangents).
    # One thread makes a run repeat itself; Scotch reads the variable at each call.  A value the
    # user has set is kept.
    os.environ.setdefault("SCOTCH_PTHREAD_NUMBER", "1")
    if comm.rank == 0:
        with gmsh_session(name) as gmsh:
            try:
                tags = _generate(b, dims, mesh_size_mm, order, gmsh, say, refine, cell)
                _check_tags(b, dims, tags, gmsh)
            except GeometryError as exc:
                error = str(exc)
            except Exception as exc:  # Gmsh raises plain Exceptions on CAD failures
                error = f"geometry '{name}': Gmsh failed ({exc})"
            error = comm.bcast(error, root=0)
            if error is None:
                mesh, ct, ft = gmshio.model_to_mesh(gmsh.model, comm, 0, gdim=3)
    else:
        error = comm.bcast(None, root=0)
        if error is None:
            mesh, ct, ft = gmshio.model_to_mesh(None, comm, 0, gdim=3)
    if error is not None:
        raise GeometryError(error)
    tags = comm.bcast(tags, root=0)
    if order > 1:  # tetrahedra (hexahedra are straight-sided)
        folded, total = folded_cells(mesh)
        if folded:
            raise GeometryError(f"fidelity.mesh_size_mm = {mesh_size_mm}: {folded} of {total} cells of the "
                                f"second-order mesh of '{name}' fold over (det J <= 0 inside the cell: a mid-edge "
                                "node placed on a surface curved more than the cell is long); refine the mesh or use "
                                "geometry_order = 1")
    return mesh, ct, ft, tags


def folded_cells(mesh: Any) -> tuple[int, int]:
    """(cells whose curved geometry map has det J <= 0 somewhere, all cells), over all ranks.

    A quadratic tetrahedron's det J is a cubic polynomial in the cell; it is sampled at its
    vertices, edge midpoints and a degree-6 rule's points (a sample, not a bound: Gmsh 4.8 has
    no Bezier-bound quality measure).  Measured on the 180 deg tube r = 2..5 mm at 3 mm: 36 of
    710 cells fold over (min det J = -26, median 15), and XDMF output then fails inside the
    pull-back ("Newton method failed to converge for non-affine geometry"); at 2 mm none do."""
    import basix
    import numpy as np
    import ufl
    from dolfinx import fem

    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    mids = np.array([(verts[i] + verts[j]) / 2 for i in range(4) for j in range(i + 1, 4)])
    rule, _ = basix.make_quadrature(basix.CellType.tetrahedron, 6)
    pts = np.vstack([verts, mids, rule])
    n = mesh.topology.index_map(3).size_local
    det = fem.Expression(ufl.JacobianDeterminant(mesh), pts).eval(np.arange(n, dtype=np.int32)).reshape(n, -1)
    folded = int((det.min(axis=1) <= 0.0).sum()) if n else 0
    return mesh.comm.allreduce(folded), mesh.comm.allreduce(n)


def write_mesh(name: str, dims: dict[str, Any], mesh_size_mm: float, order: int, path: Path, fmt: str,
               refine: int = 1, cell: str = "tetrahedron") -> Tags:
    """Write the builder's mesh with its region and facet tags: msh (Gmsh), vtu or inp via meshio."""
    b = builder(name)
    b.validate(**dims)
    check_cell(b, cell, order)
    if fmt == "inp" and cell != "tetrahedron":
        raise GeometryError(f"fidelity.cell = {cell!r}: the CalculiX deck is written for tetrahedra (C3D4 / C3D10)")
    path.parent.mkdir(parents=True, exist_ok=True)
    with gmsh_session(name) as gmsh:
        tags = _generate(b, dims, mesh_size_mm, order, gmsh, refine=refine, cell=cell)
        _check_tags(b, dims, tags, gmsh)
        msh = path.with_suffix(".msh")
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(str(msh))
    if fmt == "msh":
        return tags
    import meshio

    m = meshio.read(msh)
    msh.unlink()
    if fmt == "inp":
        write_inp(m, tags, path)
    else:
        # The tags travel as cell data (gmsh:physical); meshio's conversion of the named cell
        # sets to cell data indexes past a block when a group spans some of the blocks only.
        m.cell_sets = {}
        meshio.write(str(path), m, file_format="vtu")
    return tags


def write_inp(m: Any, tags: Tags, path: Path) -> None:
    """Abaqus/CalculiX deck: solid elements only (C3D4 / C3D10), one ELSET per volume and
    one NSET per tagged surface (for boundary conditions and pressure loads).

    meshio stores tetra10 in VTK node order, edges (01, 12, 20, 03, 13, 23), which is the
    C3D10 order, so connectivity is written as is.  (meshio's own Abaqus writer would also
    emit the boundary triangles as plane-strain CPE6 elements, which a 3D deck must not have.)
    """
    import numpy as np

    phys = m.cell_data.get("gmsh:physical")
    lines = ["*HEADING", f"{path.stem}: written by geometry.write_inp (units mm)", "*NODE"]
    lines += [f"{i + 1}, {x:.12g}, {y:.12g}, {z:.12g}" for i, (x, y, z) in enumerate(m.points)]
    next_id = 1
    for block, ids in zip(m.cells, phys):
        if block.type not in ("tetra", "tetra10"):
            continue
        etype = {"tetra": "C3D4", "tetra10": "C3D10"}[block.type]
        for name, tag in tags.cells.items():
            sel = block.data[np.asarray(ids) == tag]
            if len(sel) == 0:
                continue
            lines.append(f"*ELEMENT, TYPE={etype}, ELSET={name}")
            for conn in sel:
                lines.append(f"{next_id}, " + ", ".join(str(n + 1) for n in conn))
                next_id += 1
    for name, tag in tags.facets.items():
        nodes = set()
        for block, ids in zip(m.cells, phys):
            if block.type.startswith("triangle"):
                nodes.update(int(n) + 1 for n in block.data[np.asarray(ids) == tag].ravel())
        lines.append(f"*NSET, NSET={name}")
        srt = sorted(nodes)
        lines += [", ".join(str(n) for n in srt[i:i + 16]) for i in range(0, len(srt), 16)]
    path.write_text("\n".join(lines) + "\n")
