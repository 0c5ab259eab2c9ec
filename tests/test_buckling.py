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
def test_inertia_counts_every_levy_pressure_passed(tmp_path):
    """The ring loaded past two of its Levy pressures in six equal steps: the count of the tangent's negative
    eigenvalues (Sylvester's inertia of the LDL^T of its symmetric part) at each step equals the
    number of buckling pressures p_n = (n^2 - 1) D / R^3 passed, n = 2, 4 (the quarter ring with
    two mirror planes has the even n only): 1 from the first step (p_2 = 0.0114 kPa < 0.0125), 2
    from the step at 0.0625 kPa (p_4 = 5 p_2 = 0.0572 kPa, 9 % inside either bracket).  The second
    crossing is one the eigenvalue nearest zero cannot show (the n = 2 eigenvalue is already
    negative), so it is recorded from the count alone ("unresolved"), as on the cuff on the leg."""
    def edit(d):
        d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, 0.075]]
        d["solver"]["stability_eigenvalues"] = 1
        d["stop"] = []
    s = run(variant("ring_external", edit, dt_initial=1 / 6, dt_max=1 / 6), tmp_path, "ring")
    assert s.status == "completed", s.message
    E, nu = _elastic(0.1, 1.0)
    D, R = E * 0.5 ** 3 / (12 * (1 - nu ** 2)), 10.0
    levy_kPa = [(n * n - 1) * D / R ** 3 * 1e3 for n in (2, 4, 6)]
    p = np.array([r["pressure_kPa"] for r in s.steps])
    assert len(p) == 6
    counts = [r["tangent_negative_eigenvalues"] for r in s.steps]
    assert counts == [sum(pc < pk for pc in levy_kPa) for pk in p] == [1, 1, 1, 1, 2, 2]
    crit = _critical(s)
    assert [c["kind"] for c in crit] == ["unresolved", "unresolved"] and [c["step"] for c in crit] == [1, 5]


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
def test_half_model_finds_the_sideways_mode_by_antisymmetry(tmp_path):
    """The half column (mirror plane y = 0) with stability_antisymmetric_bc: the modes antisymmetric
    about the plane (u_x = u_z = 0 on it, u_y free) are those that sway in y, which the half model
    as meshed forbids.  A circular tube sways in y at the same Euler load as in x: the two
    crossings agree to the mesh's departure from rotational symmetry (measured 0.70047 and
    0.70051 kPa, 5e-5 apart), each a bifurcation (the antisymmetric one by symmetry), the
    antisymmetric mode's mean along y and the symmetric one's along x.  Freeing the wrong
    components gives rigid modes (an eigenvalue 0 from the first step) or no crossing."""
    def edit(d):
        d["solver"]["stability_antisymmetric_bc"] = "symmetry"
        d["stop"] = [{"qoi": "pressure_kPa", "above": 0.75}]  # past both crossings (0.70 kPa)
    s = run(variant("column_euler", edit), tmp_path, "col")
    assert s.status == "stopped", s.message
    st = json.loads((s.folder / "sidecar.json").read_text())["stability"]
    (sym,), (anti,) = st["critical_points"], st["antisymmetric"]["critical_points"]
    assert sym["kind"] == anti["kind"] == "bifurcation" and anti["load_alignment"] is None
    assert anti["t"] == pytest.approx(sym["t"], rel=1e-3)
    assert abs(sym["mode_mean_direction"][0]) > 0.5 > 1e3 * abs(sym["mode_mean_direction"][1])
    assert abs(anti["mode_mean_direction"][1]) > 0.5 > 1e3 * abs(anti["mode_mean_direction"][0])
    assert (s.folder / anti["mode_file"]).exists()
    w = [r["tangent_eigenvalue_min_antisym_MPa_mm2"] for r in s.steps]
    assert w[0] > 0 and w[-1] < 0


@pytest.mark.slow
def test_sphere_pressure_maximum_is_a_limit_point(tmp_path):
    """The thick neo-Hookean sphere's pressure maximum.  Volume control passes it and follows
    the 1D radial solution on both sides; the displacement block's lowest eigenvalue crosses
    zero once, classified a limit point, where the pressure peaks (the vertex of the parabola
    through the three steps around the largest pressure; measured 0.2 % of the path apart).
    Pressure control asked beyond it stops short of it and says that the path ends at a
    critical point, not at a solver failure."""
    def on(d):
        d.setdefault("solver", {})["stability_eigenvalues"] = 2

    vc = run(variant("sphere_volume", on), tmp_path, "vc")
    assert vc.status == "completed", vc.message
    (c,) = _critical(vc)
    assert c["kind"] == "limit" and c["load_alignment"] > 0.1
    t = np.array([r["t"] for r in vc.steps])
    p = np.array([r["pressure_kPa"] for r in vc.steps])
    i = int(p.argmax())
    assert 0 < i < len(p) - 1 and p[-1] < p[i] - 2.0  # rises, peaks, falls
    # Within the solver core's fast-fidelity bound (0.5 %) all the way: measured 3.4e-3 at the
    # maximum, 4.8e-3 at the end (inner stretch 2.15, the wall thinned to 0.6 of its thickness).
    assert vc.error_rel < 5e-3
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


def test_mode_extends_through_the_mirror_plane_with_its_parity():
    """fem.imperfection.mode_cloud: a half model's mode, reflected on its plane (normal y here):
    antisymmetric continues as phi(QX) = -Q phi(X), symmetric as Q phi(X); the plane's own nodes
    are there once."""
    import tempfile
    from pathlib import Path

    from fem.imperfection import mode_cloud
    from scenes import ImperfectionSpec

    X = np.array([[1.0, 0.0, 2.0], [1.0, 2.0, 3.0]])
    phi = np.array([[0.0, 1.0, 0.0], [0.5, 1.0, 0.25]])
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "m.npz"
        np.savez(f, X_mm=X, phi=phi)
        Xa, pa = mode_cloud(ImperfectionSpec(str(f), 0.1, "y", "antisymmetric"), f)
        Xs, ps = mode_cloud(ImperfectionSpec(str(f), 0.1, "y", "symmetric"), f)
    assert Xa.shape == (3, 3) and np.allclose(Xa[2], [1.0, -2.0, 3.0])
    assert np.allclose(pa[2], [-0.5, 1.0, -0.25]) and np.allclose(ps[2], [0.5, -1.0, 0.25])


@pytest.mark.slow
def test_seeded_column_amplifies_its_imperfection_as_southwell(tmp_path):
    """The half column's antisymmetric critical mode (the sway in y), mirrored onto the whole
    tube as an imperfection of amplitude a = 0.5 mm (L/500): below the critical load the sway
    grows as a P / (P_cr - P), so from P = P_cr / 4 to P_cr / 2 it triples (Southwell; measured
    2.994x, the rest pre-buckling shortening and the mode taken at P_cr).  A mode put in with the
    wrong parity (symmetric) seeds no y-sway at all; no seeding gives none either."""
    def half(d):
        d["solver"]["stability_antisymmetric_bc"] = "symmetry"
        d["stop"] = [{"qoi": "tangent_eigenvalue_min_antisym_MPa_mm2", "below": 0.0}]
    s = run(variant("column_euler", half), tmp_path, "half")
    (c,) = json.loads((s.folder / "sidecar.json").read_text())["stability"]["antisymmetric"]["critical_points"]
    p_cr = float(np.interp(c["t"], [0, 1], [0, 1.0]))
    mode = (s.folder / c["mode_file"]).with_suffix(".npz")

    def full(d):
        d["geometry"]["sector_deg"] = 360.0
        d["bc"] = [b for b in d["bc"] if b.get("name") != "symmetry"]
        d["solver"]["stability_eigenvalues"] = 0
        d["stop"] = []
        d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, 0.5 * p_cr]]
        d["qoi"].append({"name": "sway_y_mm", "kind": "mean_displacement", "surface": "outer", "axes": "y"})
        d["imperfection"] = {"mode": str(mode), "amplitude_mm": 0.5, "mirror": "y"}
    f = run(variant("column_euler", full, dt_initial=0.5, dt_max=0.5), tmp_path, "full")
    assert f.status == "completed", f.message
    (w1, p1), (w2, p2) = [(r["sway_y_mm"], r["pressure_kPa"]) for r in f.steps]
    amplification = (p2 / (p_cr - p2)) / (p1 / (p_cr - p1))
    assert p2 == pytest.approx(2 * p1) and amplification == pytest.approx(3.0)
    assert w2 / w1 == pytest.approx(amplification, rel=0.02)
    side = json.loads((f.folder / "sidecar.json").read_text())["imperfection"]
    assert side["largest_node_shift_mm"] == pytest.approx(0.5, rel=1e-6)


@pytest.mark.slow
def test_rigid_imperfection_changes_nothing(tmp_path):
    """A mode that is a rigid translation (0.01 mm along x) moves the whole actuator and nothing
    else: the block force and tip angle are those of the perfect geometry to 1e-6.  This holds
    only because the named lines (the plate's nose line) are located on the perfect geometry:
    located after the shift, the plate would hold no node and the force would be zero."""
    X = np.array([[x, y, z] for x in (-5.0, 90.0) for y in (-5.0, 25.0) for z in (-10.0, 10.0)])
    mode = tmp_path / "shift.npz"
    np.savez(mode, X_mm=X, phi=np.tile([1.0, 0.0, 0.0], (len(X), 1)))

    def short(d):
        d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, 5.0]]

    def seeded(d):
        short(d)
        d["imperfection"] = {"mode": str(mode), "amplitude_mm": 0.01}
    fid = {"mesh_size_mm": 8.0, "dt_initial": 0.5, "dt_max": 0.5}
    plain = run(variant("bending/8-10-16_ecoflex_0030_block", short, **fid), tmp_path, "plain")
    moved = run(variant("bending/8-10-16_ecoflex_0030_block", seeded, **fid), tmp_path, "moved")
    assert plain.status == moved.status == "completed", (plain.message, moved.message)
    a, b = plain.steps[-1], moved.steps[-1]
    assert a["block_force_N"] > 0.01
    for key in ("block_force_N", "tip_angle_deg"):
        assert b[key] == pytest.approx(a[key], rel=1e-6)
