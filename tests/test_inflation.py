"""Inflation of a thick tube (plane strain) and a thick sphere by internal follower
pressure, against the 1D radial solution of the same energy (fem/radial.py).

Bounds (solver-core issue): inner-radius stretch within 0.5 % at fast, 0.05 % at accurate.
"""

import json

import numpy as np
import pytest

from helpers import run, variant

FAST, ACCURATE = 5e-3, 5e-4


@pytest.mark.parametrize("case", ["tube_neohooke", "tube_yeoh", "tube_fiber"])
def test_tube_fast_within_bound(case, tmp_path):
    s = run(variant(case), tmp_path)
    assert s.status == "completed"
    assert s.error_rel is not None and s.error_rel < FAST


@pytest.mark.slow
def test_sphere_fast_within_bound(tmp_path):
    s = run(variant("sphere_neohooke"), tmp_path)
    assert s.status == "completed" and s.error_rel < FAST


@pytest.mark.slow
@pytest.mark.parametrize("case", ["tube_neohooke", "tube_yeoh"])
def test_tube_accurate_within_bound(case, tmp_path):
    s = run(variant(case), tmp_path, fidelity="accurate")
    assert s.status == "completed" and s.error_rel < ACCURATE


@pytest.mark.slow
def test_tube_p2_converges_at_third_order(tmp_path):
    """P2 on a curved (quadratic) geometry: the inner-radius error falls as h^3.
    The slice height follows h so that the elements keep their shape under refinement."""
    errors = []
    hs = [3.2, 1.6, 0.8]
    for h in hs:
        def height(d, h=h):
            d["geometry"]["height_mm"] = h
        scene = variant("tube_neohooke", edit=height, mesh_size_mm=h, dt_initial=0.25)
        errors.append(run(scene, tmp_path, f"h{h}").error_rel)
    rates = np.log(np.array(errors[:-1]) / np.array(errors[1:])) / np.log(2.0)
    assert np.all(rates > 2.5), (errors, rates)  # expected rate 3


def test_p1_locks_in_bending_free_inflation_too(tmp_path):
    """P1 tets at kappa/mu = 100 are far stiffer: the fast fidelity must stay P2."""
    p1 = run(variant("tube_neohooke", degree=1, quadrature_degree=2), tmp_path, "p1").error_rel
    p2 = run(variant("tube_neohooke"), tmp_path, "p2").error_rel
    assert p1 > 20 * p2


def test_fibers_stiffen_hoop_by_the_stiffness_ratio(tmp_path):
    """Small strain, incompressible: u_r = c/r makes the hoop energy (2 mu + E_f/2)(c/r^2)^2,
    so circumferential fibers cut the radial expansion by 4 mu / (4 mu + E_f)."""
    small = lambda d: d["pressure"][0].update(path=[[0.0, 0.0], [1.0, 1.0]])  # noqa: E731  1 kPa
    with_f = run(variant("tube_fiber", edit=small), tmp_path, "f").steps[-1]["inner_radius_mm"] - 10.0
    without = run(variant("tube_neohooke", edit=small), tmp_path, "n").steps[-1]["inner_radius_mm"] - 10.0
    mu, E = 0.1, 3.0
    assert with_f / without == pytest.approx(4 * mu / (4 * mu + E), rel=0.02)


def test_fibers_do_nothing_in_compression(tmp_path):
    """Suction shortens the hoop direction everywhere: fibered and plain tubes coincide."""
    suck = lambda d: d["pressure"][0].update(path=[[0.0, 0.0], [1.0, -10.0]])  # noqa: E731
    a = run(variant("tube_fiber", edit=suck), tmp_path, "f").steps
    b = run(variant("tube_neohooke", edit=suck), tmp_path, "n").steps
    assert a[-1]["inner_radius_mm"] < 10.0
    for x, y in zip(a, b):
        assert x["inner_radius_mm"] == pytest.approx(y["inner_radius_mm"], rel=1e-12, abs=0)


def test_unconverged_ramp_is_reported_not_written_as_result(tmp_path):
    """Past the limit pressure of the neo-Hookean tube (mu ln(B/A) ... ~69 kPa for B/A = 2)
    no equilibrium exists: the run must stop, say where, and mark the folder incomplete."""
    over = lambda d: d["pressure"][0].update(path=[[0.0, 0.0], [1.0, 90.0]])  # noqa: E731
    scene = variant("tube_neohooke", edit=over, dt_min=0.01)
    s = run(scene, tmp_path)
    assert s.status == "incomplete"
    assert "last converged" in s.message
    p_last = s.steps[-1]["pressure_kPa"]
    assert 45.0 < p_last < 70.0
    assert (s.folder / "INCOMPLETE").exists()
    assert all(r["newton_iterations"] < scene.solver.max_it for r in s.steps)


def test_iterative_solver_gives_the_direct_answer(tmp_path):
    """GMRES + GAMG with the rigid-body near-nullspace (scene: solver.linear = "gamg")."""
    def gamg(d):
        d["solver"] = {"linear": "gamg"}
    direct = run(variant("tube_neohooke"), tmp_path, "lu").steps
    iterative = run(variant("tube_neohooke", edit=gamg), tmp_path, "gamg").steps
    assert iterative[-1]["inner_radius_mm"] == pytest.approx(direct[-1]["inner_radius_mm"], rel=1e-7)


def test_chord_iterations_reach_the_newton_answer(tmp_path):
    """solver.jacobian_reuse_ratio reuses the factorized tangent once Newton contracts: the
    path changes, the converged state must not (both meet the same residual tolerance)."""
    def chord(d):
        d["solver"] = {**d.get("solver", {}), "jacobian_reuse_ratio": 0.5}
    newton = run(variant("tube_yeoh"), tmp_path, "newton")
    reuse = run(variant("tube_yeoh", edit=chord), tmp_path, "chord")
    assert json.loads((reuse.folder / "sidecar.json").read_text())["chord_iterations"] > 0
    assert reuse.steps[-1]["inner_radius_mm"] == pytest.approx(newton.steps[-1]["inner_radius_mm"], rel=1e-7)


@pytest.mark.slow
def test_sphere_cavity_volume_matches_the_radial_solution(tmp_path):
    """V = (4/3) pi r_a^3 with r_a from the exact 1D solution; the octant's volume times 8."""
    s = run(variant("sphere_neohooke"), tmp_path)
    for r in s.steps:
        exact = 4.0 / 3.0 * np.pi * r["reference_inner_radius_mm"] ** 3
        assert r["cavity_volume_mm3"] == pytest.approx(exact, rel=3 * FAST)


def test_max_principal_strain_is_the_inner_hoop_stretch(tmp_path):
    """Plane-strain tube: the hoop stretch r/R is kinematic (compressible or not) and is the
    largest principal stretch (lambda_r = J / lambda_theta < 1), largest at the inner wall, a/A.
    The QoI is the maximum over quadrature points of the discrete field, which overshoots a/A
    by the pointwise gradient error: measured 0.51 % / 0.37 % / 0.09 % of the stretch at 1.6 /
    0.8 / 0.4 mm.  At 1.6 and 0.8 mm it must lie within 0.6 % of a/A and get closer."""
    def edit(d):
        d["qoi"].append({"name": "strain_max", "kind": "max_principal_strain", "regions": ["wall"]})
    errors = []
    for h in (1.6, 0.8):
        last = run(variant("tube_neohooke", edit, mesh_size_mm=h), tmp_path, f"h{h}").steps[-1]
        exact = last["inner_radius_mm"] / 10.0
        errors.append(abs(1.0 + last["strain_max"] - exact) / exact)
    assert errors[0] < 6e-3 and errors[1] < errors[0], errors


def test_a_step_ending_within_rounding_of_a_kink_lands_on_it():
    """The accumulated load parameter can fall 5.55e-17 short of a kink of the path: that state
    counts as on the kink (no zero-length step after it, no extrapolation across it), and the
    next step goes from the kink by dt; a remainder below 1e-9 of the path is taken along."""
    from fem.stepping import next_time, snap_to_breakpoint

    stops = [0.3, 0.7]
    t = 0.1 + 0.1 + 0.1  # 0.30000000000000004: past the kink by rounding
    assert snap_to_breakpoint(0.3 - 5.55e-17, stops, 1.0) == 0.3
    assert snap_to_breakpoint(t, stops, 1.0) == 0.3
    assert snap_to_breakpoint(0.3 - 1e-6, stops, 1.0) == 0.3 - 1e-6
    assert next_time(0.3, 0.1, 1.0, 1.0, stops) == pytest.approx(0.4)
    assert next_time(0.25, 0.1, 1.0, 1.0, stops) == 0.3
    assert next_time(0.95, 0.05 - 1e-12, 1.0, 1.0, stops) == 1.0


def test_span_is_the_deformed_outer_radius(tmp_path):
    """The quarter tube's extent along x runs from the plane x = 0 (held) to the outer wall's
    node on the x axis: the deformed outer radius.  The outer wall's mean radius averages the
    quadratic surface between its nodes, which lies inside the circle through them by
    O((h/R)^4) = 4e-5 at h = 1.6 mm, R = 20 mm (measured: 1.2e-5 at the last step).  Over the
    wall region the span is the same."""
    def edit(d):
        d["qoi"] += [{"name": "span_x_mm", "kind": "span", "axes": "x"},
                     {"name": "wall_span_x_mm", "kind": "span", "axes": "x", "regions": ["wall"]},
                     {"name": "outer_radius_mm", "kind": "mean_radius", "surface": "outer", "axes": "xy"}]
    s = run(variant("tube_neohooke", edit), tmp_path)
    for r in s.steps:
        assert r["span_x_mm"] == pytest.approx(r["outer_radius_mm"], rel=4e-5)
        assert r["wall_span_x_mm"] == r["span_x_mm"]
    assert s.steps[-1]["span_x_mm"] > 20.5  # it moved


@pytest.mark.parametrize("case,kind", [("tube_fiber", "tangent"), ("tube_yeoh", "tangent"), ("tube_yeoh", "quadratic")])
def test_predictor_reaches_the_same_state_in_fewer_newton_iterations_than_the_secant(case, kind, tmp_path):
    """solver.predictor = "tangent" (u_n - K^-1 R(u_n, t_new), the last factorization) and
    "quadratic" (the parabola through the last three converged states): the converged states are
    the secant predictor's to the residual tolerance, in fewer Newton iterations on these smooth
    paths (the secant's extrapolation is neither the linearized response nor second order)."""
    def predictor(name):
        def edit(d):
            d["solver"] = {**d.get("solver", {}), "predictor": name}
        return edit
    runs = {k: run(variant(case, edit=predictor(k)), tmp_path, k) for k in ("secant", kind)}
    its = {k: json.loads((r.folder / "sidecar.json").read_text())["newton_iterations_total"] for k, r in runs.items()}
    last = {k: r.steps[-1]["inner_radius_mm"] for k, r in runs.items()}
    assert last[kind] == pytest.approx(last["secant"], rel=1e-7)
    assert runs[kind].error_rel < 1e-3
    assert its[kind] < its["secant"], its


def test_lagrange_weights_reproduce_a_parabola():
    """The quadratic predictor's weights: exact on every polynomial of degree 2, whatever the
    (unequal) steps; on a cubic the error is f'''/6 prod (t - t_k)."""
    from fem.stepping import lagrange_weights

    nodes, t = (0.1, 0.25, 0.3), 0.42
    w = lagrange_weights(nodes, t)
    assert sum(w) == pytest.approx(1.0, abs=1e-14)
    for f in (lambda s: 2.0 - 3.0 * s + 5.0 * s * s, lambda s: s, lambda s: 7.0):
        assert sum(wk * f(tk) for wk, tk in zip(w, nodes)) == pytest.approx(f(t), abs=1e-13)
    cubic = sum(wk * tk**3 for wk, tk in zip(w, nodes)) - t**3
    assert cubic == pytest.approx(-np.prod([t - tk for tk in nodes]), rel=1e-12)
    assert lagrange_weights((0.0, 1.0), 2.0) == pytest.approx([-1.0, 2.0])  # the secant's
