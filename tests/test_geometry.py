"""Geometry builders: tagged volumes and surfaces against hand computation; bad dimensions."""

import math

import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from geometry import GeometryError, builder, create_mesh


def measure(mesh, tags, ft, ct):
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
    vol = {n: fem.assemble_scalar(fem.form(1.0 * dx(t))) for n, t in tags.cells.items()}
    area = {n: fem.assemble_scalar(fem.form(1.0 * ds(t))) for n, t in tags.facets.items()}
    return ({k: MPI.COMM_WORLD.allreduce(v) for k, v in vol.items()},
            {k: MPI.COMM_WORLD.allreduce(v) for k, v in area.items()})


def test_tube_quarter_volumes_and_areas():
    A, B, H = 10.0, 20.0, 2.0
    mesh, ct, ft, tags = create_mesh("tube", {"inner_radius_mm": A, "outer_radius_mm": B, "height_mm": H}, 2.0, 2)
    vol, area = measure(mesh, tags, ft, ct)
    assert set(tags.facets) == {"inner", "outer", "bottom", "top", "sym_x", "sym_y"}
    assert vol["wall"] == pytest.approx(math.pi / 4 * (B ** 2 - A ** 2) * H, rel=1e-5)
    assert area["inner"] == pytest.approx(math.pi / 2 * A * H, rel=1e-5)
    assert area["outer"] == pytest.approx(math.pi / 2 * B * H, rel=1e-5)
    assert area["sym_x"] == pytest.approx((B - A) * H, rel=1e-9)
    assert area["bottom"] == pytest.approx(math.pi / 4 * (B ** 2 - A ** 2), rel=1e-5)


def test_sphere_octant_volume():
    A, B = 10.0, 20.0
    mesh, ct, ft, tags = create_mesh("sphere", {"inner_radius_mm": A, "outer_radius_mm": B}, 2.5, 2)
    vol, area = measure(mesh, tags, ft, ct)
    assert vol["wall"] == pytest.approx(math.pi / 6 * (B ** 3 - A ** 3), rel=1e-4)
    assert area["inner"] == pytest.approx(math.pi / 2 * A ** 2, rel=1e-4)


def test_straight_sided_geometry_is_worse():
    """Why geometry_order = 2: straight-sided tets of the same size cut the curved cavity wall."""
    dims = {"inner_radius_mm": 10.0, "outer_radius_mm": 20.0, "height_mm": 2.0}
    exact = math.pi / 2 * 10.0 * 2.0
    errs = []
    for order in (1, 2):
        mesh, ct, ft, tags = create_mesh("tube", dims, 2.0, order)
        errs.append(abs(measure(mesh, tags, ft, ct)[1]["inner"] - exact) / exact)
    assert errs[1] < errs[0] / 100


@pytest.mark.parametrize("dims, needle", [
    ({"inner_radius_mm": 10.0, "outer_radius_mm": 10.0}, "must exceed"),
    ({"inner_radius_mm": -1.0, "outer_radius_mm": 10.0}, "must be positive"),
    ({"inner_radius_mm": 5.0, "outer_radius_mm": 10.0, "height_mm": 0.0}, "height_mm"),
    ({"inner_radius_mm": 5.0, "outer_radius_mm": 10.0, "sector_deg": 45.0}, "sector_deg"),
])
def test_bad_tube_dimensions(dims, needle):
    with pytest.raises(GeometryError, match=needle):
        builder("tube").validate(**dims)


NAME_VARIANTS = [
    ("tube", {}), ("tube", {"sector_deg": 180.0}), ("tube", {"sector_deg": 360.0}), ("sphere", {}),
    ("actuator", {}), ("actuator", {"half": False}), ("actuator", {"fixation_mm": 10.0, "cube_mm": 10.0}),
    ("cuff", {}), ("cuff", {"periodic": True}), ("cuff", {"symmetry": "none"}), ("cuff", {"model": "A"}),
    ("cuff", {"model": "B", "symmetry": "none", "chambers": 3}),
]


@pytest.mark.parametrize("name, dims", NAME_VARIANTS)
def test_declared_names_are_the_built_ones(name, dims):
    """Scenes are checked before meshing against the names a builder declares: they must be
    exactly the (non-empty) physical groups and lines its CAD model gets."""
    from geometry.gmsh_io import gmsh_session

    b = builder(name)
    declared = b.names(**dims)
    with gmsh_session(name) as gmsh:
        tags = b.build(**dims, mesh_size_mm=8.0) if b.takes_mesh_size else b.build(**dims)
        built = {n: t for n, t in tags.facets.items() if gmsh.model.getEntitiesForPhysicalGroup(2, t).size}
    assert set(tags.cells) == set(declared.cells)
    assert set(built) == set(declared.facets)
    assert set(tags.lines) == set(declared.lines)


@pytest.mark.parametrize("name, dims, h", [("actuator", {"fiber_layer_mm": 0.5}, 2.0), ("cuff", {}, 8.0)])
def test_structured_cell_count_is_known_before_meshing(name, dims, h):
    """The structured builders count their tetrahedra from the transfinite divisions (six per
    grid box cell); the mesh-size guard relies on it."""
    from geometry.gmsh_io import gmsh_session, mesh_options

    b = builder(name)
    with gmsh_session(name) as gmsh:
        tags = b.build(**dims, mesh_size_mm=h)
        mesh_options(gmsh, h, 1)
        gmsh.model.mesh.generate(3)
        n = sum(len(gmsh.model.mesh.getElements(3, v)[1][0]) for _, v in gmsh.model.getEntities(3))
    assert tags.cells_expected == n


def test_mesh_size_too_small_is_refused_before_meshing():
    """0.03 mm on the actuator would be about 1e9 cells: refused with the estimate before Gmsh
    meshes (the check sits between the CAD model and mesh generation)."""
    with pytest.raises(GeometryError, match=r"fidelity.mesh_size_mm = 0.03: about .* cells, .* GiB for Gmsh"):
        create_mesh("actuator", {"fiber_layer_mm": 0.5}, 0.03, 2)


def _grid_nodes(name: str, dims: dict, h: float, **kw) -> tuple[int, int, set]:
    """(cells counted before meshing, cells meshed, node coordinates rounded to 1e-6 mm)."""
    from geometry.gmsh_io import gmsh_session, mesh_options

    b = builder(name)
    with gmsh_session(name) as gmsh:
        tags = b.build(**dims, mesh_size_mm=h, **kw)
        mesh_options(gmsh, h, 1)
        gmsh.model.mesh.generate(3)
        n = sum(len(gmsh.model.mesh.getElements(3, v)[1][0]) for _, v in gmsh.model.getEntities(3))
        xyz = gmsh.model.mesh.getNodes()[1].reshape(-1, 3)
    return tags.cells_expected, n, {tuple(p) for p in (xyz * 1e6).round().astype(int).tolist()}


# the graded grid of the bending references (studies/pareto_families.py: GRADED_GRID) on a 10 mm segment
GRADED_SEGMENT = {"length_mm": 10.0, "cube_mm": 5.0, "root_zone_mm": 1.0, "tip_zone_mm": 1.0,
                  "zone_size_factor": 1.0 / 6.0, "axial_size_factor": 2.0}


def test_refine_parts_are_nested_and_make_refine_2_together():
    """Each part refined alone (geometry/actuator.py: refine_parts) is a nested refinement of the
    refine = 1 grid (its nodes keep every refine = 1 node), counted before meshing as meshed, and
    lies strictly between refine 1 and 2; all four parts doubled are refine = 2, node for node."""
    from geometry.actuator import PARTS

    c1, n1, nodes1 = _grid_nodes("actuator", GRADED_SEGMENT, 6.0)
    c2, n2, nodes2 = _grid_nodes("actuator", GRADED_SEGMENT, 6.0, refine=2)
    assert c1 == n1 and c2 == n2
    for part in PARTS:
        c, n, nodes = _grid_nodes("actuator", GRADED_SEGMENT, 6.0, refine_parts={part: 2})
        assert c == n, part
        assert nodes1 <= nodes <= nodes2, part
        assert n1 < n < n2, part
    c, n, nodes = _grid_nodes("actuator", GRADED_SEGMENT, 6.0, refine_parts={p: 2 for p in PARTS})
    assert (c, n) == (c2, n2) and nodes == nodes2


def test_refine_parts_layers_divide_only_the_thin_layers():
    """{"layers": 3} cuts the SCL, the fiber layers and the inner walls in three through their
    thickness: the y grid lines of a section gain two lines inside each of the five thin y layers
    and none elsewhere (the 8-10-16 section: the SCL 0-1, the fiber layers 3-3.2 and 12.8-13, the
    inner walls 3.2-4 and 12-12.8 mm)."""
    _, _, nodes1 = _grid_nodes("actuator", GRADED_SEGMENT, 6.0)
    _, _, nodes3 = _grid_nodes("actuator", GRADED_SEGMENT, 6.0, refine_parts={"layers": 3})
    ys1 = sorted({p[1] for p in nodes1 if p[0] == 0 and p[2] == 0})
    ys3 = sorted({p[1] for p in nodes3 if p[0] == 0 and p[2] == 0})
    layers = [(0.0, 1.0), (3.0, 3.2), (3.2, 4.0), (12.0, 12.8), (12.8, 13.0)]
    new = sorted(y * 1e-6 for y in set(ys3) - set(ys1))
    thirds = sorted(a + k * (b - a) / 3 for a, b in layers for k in (1, 2))
    assert new == pytest.approx(thirds, abs=1e-5)


@pytest.mark.parametrize("parts, needle", [({"walls": 2}, r"geometry.refine_parts.walls: no such part"),
                                           ({"layers": 0}, r"geometry.refine_parts.layers = 0 must be an integer"),
                                           ({"layers": 1.5}, r"geometry.refine_parts.layers = 1.5 must be an integer"),
                                           (2, r"geometry.refine_parts = 2 must be a table")])
def test_bad_refine_parts(parts, needle):
    with pytest.raises(GeometryError, match=needle):
        builder("actuator").validate(refine_parts=parts)


@pytest.mark.parametrize("length, size, n", [(1.0, 1.0, 2), (8.0, 4.0, 3), (0.6, 0.2, 4), (1.0, 6.0, 1), (8.0, 6.0, 2),
                                             (58.0, 12.0, 5), (0.8, 6.0, 1)])
def test_grid_divisions_strictly_shorter_than_the_size(length, size, n):
    """floor(L / h) + 1 elements (geometry/grid.py: divisions), whether the length carries Gmsh's
    bounding-box padding (1e-7 mm on each side) or not: the grids measured here were built so."""
    from geometry.grid import divisions

    assert divisions(length, size) == n
    assert divisions(length + 2e-7, size) == n
