"""The cuff wrapped on a leg (geometry/leg.py, fem/interface.py).

* Geometry: every region's volume, the skin contact's area and the enclosed air against hand
  computation of the faceted cylinder (the wrap maps each grid hexahedron to a right prism on a
  planar trapezoid, area (r2^2 - r1^2) sin(dtheta) / 2: exact to round-off), for one chamber
  and for Model B's six; each chamber's own tags.
* The skin's pressure (slow): on the inflated chamber, the force the skin receives across the
  interface, recovered from the skin's stress, balances the force the tissue's constraints
  exert on it, component by component.
"""

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from geometry import create_mesh
from geometry.leg import wrap

R, RB, MEDIUM, TOP, DEPTH, BASE = 57.3, 15.0, 0.5, 1.0, 3.0, 3.0
W, H, GAP, WALL, MARGIN, SEAM = 65.0, 190.0, 10.0, 1.0, 30.0, 5.0
RC = R + MEDIUM  # the cuff's inner face


def integrate(mesh, form) -> float:
    return mesh.comm.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)


def sector(r1: float, r2: float, arcs: list[tuple[float, int]]) -> float:
    """Cross-section area of a faceted annular sector: each (arc length at R, divisions)."""
    return sum(n * 0.5 * (r2 ** 2 - r1 ** 2) * math.sin(s / n / R) for s, n in arcs)


def chords(r: float, arcs: list[tuple[float, int]]) -> float:
    return sum(n * 2 * r * math.sin(s / n / R / 2) for s, n in arcs)


def hand_volumes(h: float, model: str) -> dict[str, float]:
    n = lambda length: math.ceil(length / h - 1e-9)  # noqa: E731  (the builder's divisions)
    arc = lambda length: (length, n(length))  # noqa: E731
    chamber = [arc(H / 2 - WALL), arc(WALL)]
    beyond = [arc(SEAM), arc(math.pi * R - H / 2 - SEAM)]
    k = 1 if model == "single" else 6
    cuff_x = (W + GAP) / 2 if model == "single" else k * W + (k - 1) * GAP
    leg_x = cuff_x + (0 if model == "single" else 2 * MARGIN)
    width = W / 2 if model == "single" else k * W  # along the limb, under the chambers
    air_x = (W / 2 - WALL) if model == "single" else k * (W - 2 * WALL)
    r = [RB, R - 7.5, R - 1.5, R]
    out = {name: leg_x * sector(r[i], r[i + 1], chamber + beyond) for i, name in enumerate(("muscle", "fat", "skin"))}
    out["medium"] = width * sector(R, RC, chamber) + cuff_x * sector(R, RC, beyond)
    out["top"] = width * sector(RC, RC + TOP, chamber)
    out["air"] = air_x * sector(RC + TOP, RC + TOP + DEPTH, chamber[:1])
    out["wall"] = width * sector(RC + TOP, RC + TOP + DEPTH, chamber) - out["air"]
    outer = RC + TOP + DEPTH + BASE
    out["base"] = cuff_x * (sector(RC + TOP + DEPTH, outer, chamber) + sector(RC, outer, beyond[:1])
                            + sector(RC, RC + BASE, beyond[1:]))
    out["skin_contact"] = width * chords(R, chamber)
    out["skin_strap"] = cuff_x * chords(R, beyond)
    out["bone"] = leg_x * chords(RB, chamber + beyond)
    return out


def test_wrap_keeps_radius_and_arc():
    X = np.array([[3.0, 0.0, 40.0], [3.0, math.pi * R / 2, R], [-1.0, math.pi * R, 20.0]])
    Y = wrap(X, R)
    assert np.allclose(np.hypot(Y[:, 1], Y[:, 2]), X[:, 2]) and np.allclose(Y[:, 0], X[:, 0])
    assert np.allclose(Y[0], [3.0, 0.0, 40.0]) and np.allclose(Y[1], [3.0, R, 0.0], atol=1e-12)
    assert np.allclose(Y[2], [-1.0, 0.0, -20.0], atol=1e-12)  # s = pi R: on the plane Y = 0


@pytest.mark.parametrize("model", ["single", "B"])
def test_wrapped_volumes_and_tags_match_hand_computation(model):
    from fem.problem import cavity_volume_form

    h = 16.0
    mesh, ct, ft, tags = create_mesh("leg", {"model": model}, h, 1)
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
    dS = ufl.Measure("dS", domain=mesh, subdomain_data=ft)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)
    want = hand_volumes(h, model)
    for name in ("muscle", "fat", "skin", "medium", "top", "wall", "base"):
        assert integrate(mesh, 1.0 * dx(tags.cells[name])) == pytest.approx(want[name], rel=1e-10), name
    k = [""] if model == "single" else [f"_{i}" for i in range(1, 7)]
    contact = sum(integrate(mesh, ufl.avg(1.0) * dS(tags.facets["skin_contact" + s])) for s in k)
    assert contact == pytest.approx(want["skin_contact"], rel=1e-10)
    assert integrate(mesh, ufl.avg(1.0) * dS(tags.facets["skin_strap"])) == pytest.approx(want["skin_strap"], rel=1e-10)
    u = fem.Function(fem.VectorFunctionSpace(mesh, ("CG", 1)))
    air = sum(integrate(mesh, cavity_volume_form(u, ufl.Identity(3), ufl.FacetNormal(mesh),
                                                 ds(tags.facets["cavity" + s]))) for s in k)
    # The half model of B is cut by Y = 0 only, through the origin: the divergence theorem holds.
    assert air == pytest.approx(want["air"], rel=1e-10)
    assert integrate(mesh, 1.0 * ds(tags.facets["bone"])) == pytest.approx(want["bone"], rel=1e-10)
    assert mesh.comm.allreduce(len(ft.find(tags.facets["sym_y"])), op=MPI.SUM) > 0


def _rigid_shell(d):
    """The cuff inside a rigid textile shell (its outer faces fixed) to 30 mmHg: the cuff now
    presses the leg against the bone, which must carry that force."""
    d["bc"].append({"name": "shell", "surfaces": ["shell"], "fix": ["x", "y", "z"]})
    d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, 30.0]]
    d["qoi"] += [{"name": f"skin_{n}_z_N", "kind": "interface", "surface": s, "regions": ["skin"], "axes": "force_z",
                  "scale": 4.0} for n, s in (("contact", "skin_contact"), ("strap", "skin_strap"))]


@pytest.mark.slow
def test_skin_force_balances_the_bone_reaction(tmp_path):
    """The tissue's free body: the only forces along z are what it receives across the skin
    (recovered from the skin's stress at the interface facets: under the chamber, pushing in,
    and under the strap, pushing back) and the bone's reaction (the residual at the fixed dofs,
    exact), so they cancel up to the stress recovery's error.  Measured with the contact layer
    at kappa = 10 mu: +0.07, -0.32, -0.74, -0.87 % of the gross force at 16, 12, 8, 6 mm (one
    element through each layer), +0.85 / +0.99 % at 16 / 8 mm with two, +1.23 % at 16 mm with
    four: a recovery error of about 1 % that does not fall with the in-plane mesh (the line load
    under the walls), so the test holds the balance within 2 % at two meshes; a missing or
    mis-signed interface (the strap, 46 % of the gross force) is far outside.  The symmetry
    planes carry no z force."""
    from helpers import run, variant

    err = {}
    for h in (16.0, 8.0):
        s = run(variant("cuff/leg_chamber_sylgard184", _rigid_shell, mesh_size_mm=h, dt_initial=0.25, dt_max=0.25),
                tmp_path, f"shell{h:g}")
        assert s.status == "completed", s.message
        last = s.steps[-1]
        gross = abs(last["skin_contact_z_N"]) + abs(last["skin_strap_z_N"])
        assert last["skin_contact_z_N"] < -10.0 < 10.0 < last["skin_strap_z_N"]
        err[h] = abs(last["skin_contact_z_N"] + last["skin_strap_z_N"] + last["bone_z_N"]) / gross
        # Where the chamber lies flat on the skin it passes the air pressure on (the top layer is
        # thin and its curvature small): the sensor under the chamber's centre (measured -1.2 %
        # at 16 mm, -1.0 % at 8 mm).
        assert abs(last["sensor_kPa"] / (30.0 * 0.133322387415) - 1) < 0.03
    assert err[16.0] < 0.02 and err[8.0] < 0.02, err


def test_hoop_fibers_about_the_limb_axis():
    """The fabric's circumferential family on the wrapped cuff: a unit field tangent to the
    circles about x (orthogonal to the radius and to the axis) at every node."""
    from dolfinx import mesh as dmesh

    from fem.fibers import fiber_direction

    m = dmesh.create_box(MPI.COMM_WORLD, [np.array([-5.0, -40.0, 20.0]), np.array([5.0, 40.0, 60.0])], [2, 4, 4])
    V = fem.VectorFunctionSpace(m, ("CG", 1))
    a = fem.Function(V)
    a.interpolate(fem.Expression(fiber_direction("circumferential_x", ufl.SpatialCoordinate(m), 0.0, {}),
                                 V.element.interpolation_points()))
    A = a.x.array.reshape(-1, 3)
    X = V.tabulate_dof_coordinates()
    assert np.allclose(np.linalg.norm(A, axis=1), 1.0)
    assert np.allclose(A[:, 0], 0.0) and np.allclose(A[:, 1] * X[:, 1] + A[:, 2] * X[:, 2], 0.0, atol=1e-12)
