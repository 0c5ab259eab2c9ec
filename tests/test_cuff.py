"""Compression cuff (geometry/cuff.py, cases/cuff/): geometry against hand computation, the
clamped-plate limit, symmetry reduction, volume control and leg contact."""

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem.problem import cavity_volume_form
from geometry import GeometryError, builder, create_mesh
from geometry.cuff import cavity_volume_mm3

from helpers import run, variant

W, H, GAP, WALL, BASE, DEPTH, TOP, CH = 65.0, 190.0, 10.0, 1.0, 3.0, 3.0, 1.0, 6.0  # the builder's defaults
PLATE_T = 2.0  # the clamped-plate test's layer: w/t stays small at 2 Pa


def hand_volumes(model: str, n: int) -> dict[str, float]:
    """Tagged volumes (mm^3) of the whole device, by hand."""
    n = 1 if model == "single" else n
    footprint = n * W + (n - 1) * GAP
    wall = n * (W * H - (W - 2 * WALL) * (H - 2 * WALL)) * DEPTH
    top = n * W * H * TOP
    if model == "A":  # channel walls across each gap, minus the openings in the chamber walls; channel roofs
        wall += (n - 1) * (2 * WALL * GAP - 2 * CH * WALL) * DEPTH
        top += (n - 1) * (CH + 2 * WALL) * GAP * TOP
    return {"base": footprint * H * BASE, "wall": wall, "top": top}


def integrate(mesh, form) -> float:
    return mesh.comm.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)


@pytest.mark.parametrize("model, symmetry", [("single", "quarter"), ("single", "none"), ("B", "quarter"),
                                             ("A", "quarter"), ("A", "none")])
def test_tagged_volumes_and_air_match_hand_computation(model, symmetry):
    dims = {"model": model, "chambers": 6, "symmetry": symmetry}
    mesh, ct, ft, tags = create_mesh("cuff", dims, 8.0, 1)
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)
    f = 0.25 if symmetry == "quarter" else 1.0
    for name, v in hand_volumes(model, 6).items():
        assert integrate(mesh, 1.0 * dx(tags.cells[name])) == pytest.approx(f * v, rel=1e-10), name
    wanted = {"cavity", "edge", "bottom", "top"} | ({"sym_x", "sym_y"} if symmetry == "quarter" else set())
    assert wanted <= set(tags.facets) and set(tags.facets) <= wanted | {"free", "period"}
    # The enclosed air from the cavity walls (divergence theorem) against the hand formula.
    u = fem.Function(fem.VectorFunctionSpace(mesh, ("CG", 1)))
    air = integrate(mesh, cavity_volume_form(u, ufl.Identity(3), ufl.FacetNormal(mesh), ds(tags.facets["cavity"])))
    assert air == pytest.approx(f * cavity_volume_mm3(**dims), rel=1e-10)
    # The bottom face is the whole footprint; the top face the chambers (and channel roofs).
    assert integrate(mesh, 1.0 * ds(tags.facets["bottom"])) == pytest.approx(
        f * hand_volumes(model, 6)["base"] / BASE, rel=1e-10)


def test_periodic_chamber_carries_half_gaps():
    """The reduced model of an inner chamber: half a gap of base each side, end faces 'period'."""
    mesh, ct, ft, tags = create_mesh("cuff", {"model": "single", "periodic": True}, 8.0, 1)
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)
    assert integrate(mesh, 1.0 * dx(tags.cells["base"])) == pytest.approx((W + GAP) * H * BASE / 4, rel=1e-10)
    assert integrate(mesh, 1.0 * ds(tags.facets["period"])) == pytest.approx(BASE * H / 2, rel=1e-10)
    with pytest.raises(GeometryError, match="periodic applies to model 'single'"):
        builder("cuff").validate(model="B", periodic=True)


def test_enclosed_volume_of_a_homogeneously_deformed_cavity():
    """x = A X maps the box cavity to a parallelepiped of volume det(A) V0, exactly: the volume
    formula (Nanson + divergence theorem) must give it for any A, P2 displacement included."""
    mesh, ct, ft, tags = create_mesh("cuff", {"model": "single", "symmetry": "none"}, 8.0, 1)
    V = fem.VectorFunctionSpace(mesh, ("CG", 2))
    u = fem.Function(V)
    A = np.array([[1.3, 0.2, -0.1], [0.05, 0.9, 0.3], [0.1, -0.2, 1.6]])
    u.interpolate(lambda x: (A - np.eye(3)) @ x)
    F = ufl.Identity(3) + ufl.grad(u)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)
    vol = integrate(mesh, cavity_volume_form(u, F, ufl.FacetNormal(mesh), ds(tags.facets["cavity"])))
    assert vol == pytest.approx(np.linalg.det(A) * cavity_volume_mm3(model="single"), rel=1e-10)


@pytest.mark.parametrize("dims, needle", [
    ({"model": "C"}, "geometry.model = 'C'"),
    ({"wall_mm": 40.0}, "wall_mm = 40.0: two walls do not fit"),
    ({"model": "A", "channel_width_mm": 200.0}, "channel_width_mm = 200.0"),
    ({"model": "B", "chambers": 5}, "needs one chamber or an even number"),
    ({"top_mm": -1.0}, "top_mm = -1.0 must be positive"),
    ({"model": "B", "gap_mm": 0.0}, "gap_mm = 0.0 must be positive"),
])
def test_bad_cuff_dimensions(dims, needle):
    with pytest.raises(GeometryError, match=needle):
        builder("cuff").validate(**dims)


def _plate(d, thickness_size_mm):
    """The chamber's top layer as a clamped plate: stiff walls and base, no gravity, 2 Pa."""
    d["geometry"]["thickness_size_mm"] = thickness_size_mm
    d["geometry"]["top_mm"] = PLATE_T
    stiff = {"law": "neo_hookean", "mu_MPa": 1000.0, "kappa_over_mu": 100.0}
    soft = {"law": "neo_hookean", "mu_MPa": 1.0, "kappa_over_mu": 100.0}
    d["materials"] = {"base": stiff, "wall": stiff, "top": soft}
    d.pop("gravity")
    d["pressure"] = [{"surfaces": ["cavity"], "unit": "Pa", "path": [[0.0, 0.0], [1.0, 2.0]]}]
    # The stiff walls (1e5 MPa) put the residual's round-off floor near 4e-9 N; the load is 6e-3 N.
    d["solver"] = {"max_it": 15, "atol": 1e-7}


@pytest.mark.slow
def test_chamber_at_small_pressure_is_a_clamped_plate(tmp_path):
    """Timoshenko & Woinowsky-Krieger, Table 35: clamped rectangular plate under uniform load,
    w_max = alpha q a^4 / D, alpha = 0.00260 for b/a >= 2.5 (b/a = 188/63 = 2.98), with the
    first-order shear correction of a clamped strip, 1 + 8 t^2 / ((1 - nu) kappa_s a^2),
    kappa_s = 5/6 (1.9 % here, a/t = 31.5).  w/t = 0.015: small deflection."""
    mu, kappa, t, a, q = 1.0, 100.0, PLATE_T, W - 2 * WALL, 2e-6
    E = 9 * kappa * mu / (3 * kappa + mu)
    nu = (3 * kappa - 2 * mu) / (2 * (3 * kappa + mu))
    D = E * t ** 3 / (12 * (1 - nu ** 2))
    w_ref = 0.00260 * q * a ** 4 / D * (1 + 8 * t ** 2 / ((1 - nu) * 5 / 6 * a ** 2))
    errors = {}
    for h, ts in ((4.0, 2.0), (2.0, 1.0)):
        s = run(variant("cuff/base_cycle", lambda d, ts=ts: _plate(d, ts), mesh_size_mm=h, dt_initial=1.0,
                        dt_max=1.0), tmp_path, f"plate{h}")
        assert s.status == "completed", s.message
        errors[h] = abs(s.steps[-1]["inflation_mm"] / w_ref - 1)
    # measured: 7.7 % (one element through the layer, 4 mm) and 0.7 % (two, 2 mm)
    assert errors[2.0] < 0.015
    assert errors[2.0] < 0.2 * errors[4.0]


def _to_30(d, symmetry):
    d["geometry"]["symmetry"] = symmetry
    d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, 30.0]]
    if symmetry == "none":
        d["bc"] = [d["bc"][0]]  # the symmetry planes are gone


@pytest.mark.slow
def test_quarter_chamber_matches_full_chamber(tmp_path):
    out = {}
    for sym in ("quarter", "none"):
        s = run(variant("cuff/base_cycle", lambda d, sym=sym: _to_30(d, sym), mesh_size_mm=8.0, dt_initial=0.1,
                        dt_max=0.25), tmp_path, sym)
        assert s.status == "completed", s.message
        out[sym] = s
    w_q, w_f = out["quarter"].steps[-1]["inflation_mm"], out["none"].steps[-1]["inflation_mm"]
    assert w_q > 5.0  # 30 mmHg lifts the top layer by several mm: a finite-strain state
    assert abs(w_q / w_f - 1) < 0.01  # measured 0.2 % (the structured tets are split differently)
    assert out["none"].dofs > 3.5 * out["quarter"].dofs


def _tube_cavity(d):
    d["qoi"].append({"name": "cavity_volume_mm3", "kind": "cavity_volume", "surface": "inner", "axes": "xy",
                     "scale": 4.0})
    d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, 30.0]]
    d.pop("reference")


def test_volume_control_gives_back_the_pressure(tmp_path):
    """Pressure control to 30 kPa reaches a cavity volume; volume control to that volume must
    need the same pressure (same discrete problem: to the solver's tolerance)."""
    pc = run(variant("tube_neohooke", _tube_cavity), tmp_path, "pc")
    assert pc.status == "completed"
    V_end = pc.steps[-1]["cavity_volume_mm3"]
    dims = variant("tube_neohooke").geometry
    mesh, ct, ft, tags = create_mesh("tube", dims, variant("tube_neohooke").fidelity(None).mesh_size_mm, 2)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)
    u = fem.Function(fem.VectorFunctionSpace(mesh, ("CG", 2)))
    V0 = 4.0 * integrate(mesh, cavity_volume_form(u, ufl.Identity(3), ufl.FacetNormal(mesh),
                                                  ds(tags.facets["inner"]), (0, 1)))
    assert V0 == pytest.approx(math.pi * 10.0 ** 2 * 2.0, rel=1e-5)  # quadratic geometry of the circle

    def vc(d):
        _tube_cavity(d)
        d["pressure"] = [{"surfaces": ["inner"], "unit": "kPa", "control": "volume", "volume_scale": 4.0,
                          "volume_axes": "xy", "added_volume_mL": [[0.0, 0.0], [1.0, (V_end - V0) / 1e3]]}]
        d.setdefault("solver", {})["continuation"] = "volume"

    s = run(variant("tube_neohooke", vc), tmp_path, "vc")
    assert s.status == "completed", s.message
    assert s.steps[-1]["cavity_volume_mm3"] == pytest.approx(V_end, rel=1e-9)
    assert s.steps[-1]["pressure_kPa"] == pytest.approx(30.0, rel=1e-7)


def _contact(d):
    d.pop("gravity")
    d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, 60.0]]
    d["contact"]["gap_mm"] = 2.0
    d["qoi"].append({"name": "support_z_N", "kind": "reaction", "bc": "support", "axes": "z", "scale": 4.0})


@pytest.mark.slow
def test_contact_force_balance_and_penetration(tmp_path):
    """Against the rigid plane: penetration within the penalty's tolerance; the air in a closed
    cavity exerts no net force, so the contact force must equal the support's reaction; where
    the membrane lies flat on the plane it passes the air pressure on (contact = air)."""
    s = run(variant("cuff/contact_sylgard184", _contact, mesh_size_mm=6.0, dt_initial=0.05, dt_max=0.1),
            tmp_path, "c")
    assert s.status == "completed", s.message
    last = s.steps[-1]
    p_air = 60.0 * 0.133322387415  # kPa
    assert last["contact_force_N"] > 10.0
    # Tolerance 1 % of the 2 mm top layer; the largest penetration sits under the concentrated
    # reaction at the edge of the contact zone (measured 0.0013 mm on this 6 mm mesh, 0.0094 mm on
    # 4 mm at 1.7x the cost; p / k = 8e-5 mm where flat).
    assert 0.0 < last["penetration_mm"] < 0.02
    assert abs(last["contact_force_N"] - abs(last["support_z_N"])) < 1e-3 * last["contact_force_N"]
    field = np.loadtxt(tmp_path / "c" / "contact_pressure.csv", delimiter=",", skiprows=1)
    pc = field[:, 4]  # per facet: the pressure the penalty transmits
    assert abs(np.median(pc[pc > 0]) / p_air - 1) < 0.1
