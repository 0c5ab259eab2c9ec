"""Structural stability along a load path (fem.stability): the tangent's lowest eigenvalue
crosses zero at the critical loads of closed forms, and is classified by the mode's alignment
with the load vector (bifurcation: orthogonal; limit point: not).  Arc-length continuation
(fem.bordered.ArcLengthNewton) passes a limit point of the load."""

import json
import math

import numpy as np
import pytest

from helpers import run, variant


def _elastic(mu: float, kappa: float) -> tuple[float, float]:
    """Small-strain E, nu of a neo-Hookean solid with shear modulus mu and bulk modulus kappa."""
    return 9 * kappa * mu / (3 * kappa + mu), (3 * kappa - 2 * mu) / (2 * (3 * kappa + mu))


def _critical(summary) -> list[dict]:
    return json.loads((summary.folder / "sidecar.json").read_text())["stability"]["critical_points"]


@pytest.mark.slow
def test_ring_buckles_at_levy_pressure(tmp_path):
    """A thin ring under external follower pressure: p_cr = 3 D / R^3 (Levy), D the plane-strain
    bending stiffness, at the n = 2 mode.  Error budget: thick-ring terms O((t/R)^2) = 0.25 %,
    the 0.5 mm mesh (one P2 cell through the wall); measured +0.29 %.  A wrong load vector or
    bookkeeping of the crossing (e.g. taking the last step's load) is off by >= 5 %."""
    scene = variant("ring_external")
    s = run(scene, tmp_path, "ring")
    assert s.status == "stopped", s.message
    E, nu = _elastic(0.1, 1.0)
    R, t = 10.0, 0.5
    p_cr_kPa = 3 * E * t ** 3 / (12 * (1 - nu ** 2)) / R ** 3 * 1e3
    (c,) = _critical(s)
    assert c["kind"] == "bifurcation" and c["load_alignment"] < 1e-6
    p_c = float(np.interp(c["t"], [0, 1], [0, 0.02]))
    assert p_c == pytest.approx(p_cr_kPa, rel=0.01)
    # the eigenvalue falls linearly with the load (the pre-buckling state is a uniform
    # compression: K(p) = K0 - p Kg), so the interpolated crossing is exact to round-off
    w = np.array([r["tangent_eigenvalue_min_MPa_mm2"] for r in s.steps])
    assert np.ptp(np.diff(w)) < 1e-3 * abs(np.diff(w)).mean()
    assert (tmp_path / "ring" / c["mode_file"]).exists()
    # the n = 2 ovalization, w ~ cos 2 theta: on the quarter its mean moves out along one axis
    # and in along the other by as much, and not at all along the ring's axis
    mx, my, mz = c["mode_mean_direction"]
    assert mx * my < 0 and abs(abs(mx) / abs(my) - 1) < 1e-3 and abs(mz) < 1e-6


@pytest.mark.slow
def test_column_buckles_at_euler_load(tmp_path):
    """A clamped-pinned tube column: P = (4.4934 / L)^2 E I, reduced for shear (Engesser, Cowper's
    k of a hollow circle).  Measured sigma_cr = 0.7005 kPa at 2 mm, 0.6983 kPa at 1.4 mm against
    0.6932 kPa: +1.05 %, of which the mesh is ~0.4 % (the two levels) and the pre-buckling
    shortening (eps = 0.23 %, which raises P by O(eps) in several ways) the rest.  Clamped-clamped
    (4 pi^2) or pinned-pinned (pi^2) would be off by 2x."""
    s = run(variant("column_euler"), tmp_path, "col")
    assert s.status == "stopped", s.message
    E, nu = _elastic(0.1, 10.0)
    a, b, L = 2.0, 5.0, 250.0
    area, inertia = math.pi * (b ** 2 - a ** 2), math.pi * (b ** 4 - a ** 4) / 4
    P_E = 4.4934 ** 2 * E * inertia / L ** 2
    m = a / b
    k = 6 * (1 + nu) * (1 + m ** 2) ** 2 / ((7 + 6 * nu) * (1 + m ** 2) ** 2 + (20 + 12 * nu) * m ** 2)
    P = P_E / (1 + P_E / (k * 0.1 * area))
    (c,) = _critical(s)
    assert c["kind"] == "bifurcation"
    sigma_kPa = float(np.interp(c["t"], [0, 1], [0, 1.0]))
    assert sigma_kPa == pytest.approx(P / area * 1e3, rel=0.015)


@pytest.mark.slow
def test_sphere_pressure_maximum_is_a_limit_point(tmp_path):
    """The thick neo-Hookean sphere's pressure maximum.  Volume control passes it: the
    displacement block's lowest eigenvalue crosses zero once, classified a limit point, where
    the pressure peaks (the vertex of the parabola through the three steps around the largest
    pressure; measured 0.2 % of the path apart).  Pressure control stops short of it and says
    that the path ends at a critical point, not at a solver failure."""
    def on(d):
        d.setdefault("solver", {})["stability_eigenvalues"] = 2

    vc = run(variant("sphere_volume", on), tmp_path, "vc")
    assert vc.status == "completed", vc.message
    (c,) = _critical(vc)
    assert c["kind"] == "limit" and c["load_alignment"] > 0.1
    t = np.array([r["t"] for r in vc.steps])
    p = np.array([r["pressure_kPa"] for r in vc.steps])
    i = int(p.argmax())
    a2, a1, _ = np.polyfit(t[i - 1:i + 2], p[i - 1:i + 2], 2)
    assert abs(c["t"] - (-a1 / (2 * a2))) < 0.005
    pc = run(variant("sphere_pressure_limit", on), tmp_path, "pc")
    assert pc.status == "incomplete" and pc.message.startswith("no convergence")
    assert "critical point of the structure" in pc.message
    assert pc.steps[-1]["pressure_kPa"] <= p[i] * 1.002

    def arc(d):
        on(d)
        d["solver"]["continuation"] = "arc_length"
        d["stop"] = [{"qoi": "inner_radius_mm", "above": 21.0}]

    # Arc length on the same pressure path passes the maximum and follows the falling branch:
    # within the fast bound (5e-3 of the largest pressure) of the exact pressure at the FEM's
    # radius (measured 4.6e-3 at r = 21 mm, as volume control's 4.8e-3), the same maximum as
    # volume control (measured 81.306 / 81.305 kPa), and a limit point where it peaks
    al = run(variant("sphere_pressure_limit", arc), tmp_path, "al")
    assert al.status == "stopped", al.message
    pa = np.array([r["pressure_kPa"] for r in al.steps])
    j = int(pa.argmax())
    assert 0 < j < len(pa) - 1 and pa[-1] < pa[j] - 2.0
    assert al.error_rel < 5e-3
    assert pa[j] == pytest.approx(p[i], rel=1e-3)
    (c,) = _critical(al)
    # the eigenvalue changes sign between the peak step and a neighbour (1-based step numbers);
    # t, the load parameter, is not monotone there, so the step says where, not t
    assert c["kind"] == "limit" and c["step"] in (j + 1, j + 2)


@pytest.mark.slow
def test_arc_length_lands_on_the_end_load(tmp_path):
    """A path without a limit point: arc length ends exactly on the last load (a load-controlled
    landing step) and stays within the tube's fast bound against the radial solution."""
    def arc(d):
        d.setdefault("solver", {})["continuation"] = "arc_length"

    s = run(variant("tube_neohooke", arc), tmp_path)
    assert s.status == "completed", s.message
    assert s.steps[-1]["pressure_kPa"] == pytest.approx(45.0, rel=1e-12)
    assert s.error_rel < 5e-3
    assert all(b["t"] > a["t"] for a, b in zip(s.steps, s.steps[1:]))
