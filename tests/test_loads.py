"""The loads as objects (fem.loads): each load's dR/dt against differences of the residual in t,
the slope of a path at its kinks, and gravity as the parameter of both strategies (load steps
and arc length) on a cantilever under its own weight against beam theory."""

import math

import numpy as np
import pytest
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc

from fem.loads import path_slope
from fem.newton import assemble_free
from fem.problem import build_mechanics
from geometry import create_mesh

from helpers import run, variant

CYCLE = ((0.0, 0.0), (23.0, 120.0), (30.0, 120.0), (37.0, 0.0))


def test_path_slope_is_taken_from_the_right():
    """At a kink the slope is the segment's ahead (what a forward difference sees); 0 outside."""
    rise, fall = 120.0 / 23.0, -120.0 / 7.0
    assert [path_slope(CYCLE, t) for t in (-1.0, 0.0, 10.0, 23.0, 25.0, 30.0, 33.0, 37.0, 40.0)] == \
        pytest.approx([0.0, rise, rise, 0.0, 0.0, fall, fall, 0.0, 0.0], rel=1e-15)


def _mechanics(edit):
    scene = variant("tube_neohooke", edit=edit, mesh_size_mm=5.0)
    fid = scene.fidelity(None)
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.geometry, fid.mesh_size_mm, fid.geometry_order)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags)
    mech.u.interpolate(lambda x: np.stack([0.08 * x[0] + 0.02 * x[1], 0.05 * x[1] + 0.01 * x[0], 0.01 * x[2]]))
    return mech


def _cycle(d):
    d["pressure"][0]["path"] = [list(p) for p in CYCLE]
    d["materials"]["wall"]["density_kg_m3"] = 1000.0
    d["gravity"] = {"g_m_s2": [0.0, -9.81, 0.0]}  # constant beside the pressure: no part of dR/dt


def _weight_only(d):
    d.pop("pressure")
    d.pop("reference", None)
    d["qoi"] = [q for q in d["qoi"] if q["kind"] not in ("pressure", "reaction")]
    d["materials"]["wall"]["density_kg_m3"] = 1000.0
    d["gravity"] = {"g_m_s2": [0.0, -9.81, 0.0]}  # the only load: it ramps, s = t / t_end


def _plate(d):
    """A rigid plate on the tube's top face (z = 2 mm) moving down by 0.5 mm over the path, beside
    the inner pressure: at the deformed state of _mechanics the whole face is in contact."""
    d["contact"] = {"surface": "top", "axis": "z", "gap_mm": 0.0, "penalty_MPa_per_mm": 100.0,
                    "travel_mm": [[0.0, 0.0], [1.0, 0.5]]}
    d["bc"] = [b for b in d["bc"] if b.get("surfaces") != ["bottom", "top"]] + [{"surfaces": ["bottom"], "fix": ["z"]}]


EDITS = {"cycle": _cycle, "weight": _weight_only, "plate": _plate}


@pytest.mark.parametrize("case,t", [("cycle", 11.0), ("cycle", 23.0), ("cycle", 33.0), ("weight", 0.4),
                                    ("plate", 0.4)])
def test_load_vector_is_dR_dt(case, t):
    """dR/dt (Mechanics.load_vector) against (R(t + h) - R(t)) / h at a deformed state, h = 0.1:
    every term is linear in its parameter, so the difference is exact to round-off on a segment.
    At the hold's start (t = 23) the left slope would be off by 100 %."""
    mech = _mechanics(EDITS[case])
    R = fem.form(mech.R)
    b0, b1 = (fpetsc.create_vector(R) for _ in range(2))
    h = 0.1  # inside every segment tested; the round-off of R (internal forces ~ 1e5 x the weight) is eps |R| / h
    mech.set_load(t + h)
    assemble_free(b1, R, mech.bcs)
    mech.set_load(t)
    assemble_free(b0, R, mech.bcs)
    b1.axpy(-1.0, b0)
    b1.scale(1.0 / h)
    f = assemble_free(fpetsc.create_vector(R), fem.form(mech.load_vector), mech.bcs)
    if case == "cycle" and t == 23.0:  # the hold: the pressure does not change, gravity is constant
        assert f.norm() == 0.0 and b1.norm() < 1e-12 * b0.norm()
        return
    assert f.norm() > 0.0
    f.axpy(-1.0, b1)
    assert f.norm() < 1e-8 * b1.norm()


G_X = 0.00128  # m/s^2: a tip deflection of L / 880


def _cantilever(d):
    """The column of column_euler.toml (250 mm) clamped at its base and free at its top, in its own
    weight across its axis (the half model's mirror plane y = 0 keeps the sway in x)."""
    d.pop("pressure")
    d["materials"]["wall"]["density_kg_m3"] = 1000.0
    d["gravity"] = {"g_m_s2": [-G_X, 0.0, 0.0]}
    d["bc"] = [b for b in d["bc"] if b.get("surfaces") != ["top"]]
    d["stop"] = []
    d["solver"] = {}
    d["qoi"] = [{"name": "tip_ux_mm", "kind": "mean_displacement", "surface": "top", "axes": "x"}]


@pytest.mark.slow
def test_gravity_ramp_bends_a_cantilever_as_beam_theory(tmp_path):
    """Tip deflection of a cantilever tube under its own weight q = rho g A: Timoshenko,
    w = q L^4 / (8 E I) + q L^2 / (2 k G A), Cowper's k of a hollow circle (the shear term is
    0.2 %); w / L = 1.1e-3, so linear.  Gravity is the scene's only load: the load steps ramp it
    (the deflection at t = 0.5 is half the last), and the arc length follows it as its load
    parameter (its load vector is the weight's) to the same state.  Measured (mean u_x of the
    top face): -1.48 % at 2 mm, -1.09 % at 1.4 mm, about -0.95 % extrapolated (order 4 from 2, 1.4
    and 1 mm on a 100 mm column): the 3D clamp, which holds the root's warping and Poisson
    contraction, is ~1 % stiffer than the beam, as in test_column_buckles_at_euler_load.  A weight
    counted twice (both halves) or a gravity left at full load from the first step would fail."""
    load = run(variant("column_euler", _cantilever, dt_initial=0.5, dt_max=0.5), tmp_path, "load")

    def arc(d):
        _cantilever(d)
        d["solver"] = {"continuation": "arc_length"}

    by_arc = run(variant("column_euler", arc, dt_initial=0.5, dt_max=0.5), tmp_path, "arc")
    assert load.status == "completed" and by_arc.status == "completed", (load.message, by_arc.message)
    w = [r["tip_ux_mm"] for r in load.steps]
    assert [r["t"] for r in load.steps] == pytest.approx([0.5, 1.0])
    assert w[0] == pytest.approx(0.5 * w[1], rel=2e-3)
    mu, kappa = 0.1, 10.0
    E, nu = 9 * kappa * mu / (3 * kappa + mu), (3 * kappa - 2 * mu) / (2 * (3 * kappa + mu))
    a, b, L = 2.0, 5.0, 250.0
    area, inertia = math.pi * (b ** 2 - a ** 2), math.pi * (b ** 4 - a ** 4) / 4
    m = a / b
    k = 6 * (1 + nu) * (1 + m ** 2) ** 2 / ((7 + 6 * nu) * (1 + m ** 2) ** 2 + (20 + 12 * nu) * m ** 2)
    q = 1e-9 * 1000.0 * G_X * area  # N/mm
    w_ref = q * L ** 4 / (8 * E * inertia) + q * L ** 2 / (2 * k * mu * area)
    print(f"tip {w[1]:.6g} mm against {w_ref:.6g} mm ({-w[1] / w_ref - 1:+.3%}); "
          f"arc {by_arc.steps[-1]['tip_ux_mm']:.9g}")
    assert -w[1] == pytest.approx(w_ref, rel=0.02)
    assert by_arc.steps[-1]["t"] == pytest.approx(1.0, rel=1e-12)
    assert by_arc.steps[-1]["tip_ux_mm"] == pytest.approx(w[1], rel=1e-6)


def _uniaxial_nominal_stress(lam: float, mu: float, kappa: float) -> float:
    """P_zz of the compressible neo-Hookean of the solver, W = mu/2 (J^-2/3 I1 - 3) +
    kappa/4 (J^2 - 1 - 2 ln J), in uniaxial stretch lam with the lateral stretch m that leaves
    the lateral faces free (dW/dm = 0, by bisection)."""
    def dW(l1, l2, l3, i):  # dW/dlam_i
        lams = (l1, l2, l3)
        J, I1 = l1 * l2 * l3, l1 * l1 + l2 * l2 + l3 * l3
        return mu / 2 * J ** (-2 / 3) * (2 * lams[i] - 2 / 3 * I1 / lams[i]) + kappa / 2 * (J - 1 / J) * J / lams[i]

    lo, hi = 0.5, 2.0
    for _ in range(200):
        m = 0.5 * (lo + hi)
        lo, hi = (m, hi) if dW(m, m, lam, 0) < 0 else (lo, m)
    return dW(m, m, lam, 2)


@pytest.mark.slow
def test_a_moving_plate_compresses_a_short_tube_as_the_closed_form(tmp_path):
    """The plate of [contact] as a load: a frictionless rigid plate moves 1 mm down onto a tube
    10 mm high (r 10..20 mm, quarter, bottom held in z only), uniaxial compression to stretch 0.9.
    Its contact force against A0 |P_zz(0.9)| of the same energy (the penetration, force / (k A0),
    is 2e-6 of the travel at k = 1e4 MPa/mm), by load steps and by arc length with the plate's
    travel as the continuation parameter (its load vector k H(g) d'(t) v_z, fem.loads.Contact),
    and by load steps with the viscous regularization armed.  Measured by load steps:
    7.859166 N against 7.859194 N (-3.6e-6)."""
    def edit(d):
        d["geometry"]["height_mm"] = 10.0
        d.pop("pressure")
        d.pop("reference")
        d["bc"] = [b for b in d["bc"] if b.get("surfaces") != ["bottom", "top"]]
        d["bc"].append({"surfaces": ["bottom"], "fix": ["z"]})
        d["contact"] = {"surface": "top", "axis": "z", "gap_mm": 0.0, "penalty_MPa_per_mm": 1e4,
                        "travel_mm": [[0.0, 0.0], [1.0, 1.0]]}
        d["qoi"] = [{"name": "plate_force_N", "kind": "contact", "surface": "top", "axes": "force"},
                    {"name": "top_uz_mm", "kind": "mean_displacement", "surface": "top", "axes": "z"}]

    import json

    A0 = math.pi / 4 * (20.0 ** 2 - 10.0 ** 2)
    exact = A0 * abs(_uniaxial_nominal_stress(0.9, 0.1, 10.0))
    # "viscous": load steps with the viscous regularization armed; the plate is the only load its
    # force ratio can be measured against (before, that scene failed in its set-up)
    for strategy in ("load", "arc_length", "viscous"):
        def with_strategy(d, strategy=strategy):
            edit(d)
            d["solver"] = ({"stabilization_viscosity_MPa_s": 1e-2} if strategy == "viscous"
                           else {"continuation": strategy})
        summary = run(variant("tube_neohooke", with_strategy), tmp_path, strategy)
        assert summary.ok, summary.message
        last = json.loads((summary.folder / "history.json").read_text())["steps"][-1]
        assert last["top_uz_mm"] == pytest.approx(-1.0, abs=1e-4)
        assert last["plate_force_N"] == pytest.approx(exact, rel=1e-4), (strategy, last["plate_force_N"], exact)
