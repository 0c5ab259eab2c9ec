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
