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
