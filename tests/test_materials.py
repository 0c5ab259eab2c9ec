"""Constitutive laws at homogeneous deformations against hand-derived closed forms.

The FEM differentiates the energy with ufl.diff; here the resulting Cauchy stress is
evaluated on a one-cell mesh and compared with the textbook expressions for an
I1bar-J-I4 energy (Holzapfel, Nonlinear Solid Mechanics, ch. 6):
    sigma = (2/J) W1 dev(bbar) + U'(J) I + (2/J) Wf'(I4) (F a0) x (F a0),
    bbar = J^(-2/3) F F^T,  W1 = dW/dI1bar.
"""

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI
from petsc4py import PETSc

from materials.energy import strain_energy
from materials.errors import MaterialError
from materials.laws import Fiber, NeoHookean, PowerLaw, Volumetric, Yeoh
from materials.presets import law_from_preset, presets

LAWS = {
    "neo_hookean": NeoHookean(mu_MPa=0.1),
    "yeoh_a15": law_from_preset("yeoh_a15"),
    "yeoh_a10": law_from_preset("yeoh_a10"),
    "power_law_ds10": law_from_preset("datasheet_dragon_skin_10"),
}


def deformations():
    lam = 1.35
    return {
        # uniaxial stretch with a slightly compressible lateral contraction
        "uniaxial": np.diag([lam, 1.01 * lam ** -0.5, 1.01 * lam ** -0.5]),
        "equibiaxial": np.diag([lam, lam, 0.98 * lam ** -2]),
        "simple_shear": np.array([[1.0, 0.6, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    }


def ufl_cauchy(Fnum, iso, vol, fibers):
    """Cauchy stress from ufl.diff of the energy, evaluated at a constant F."""
    m = mesh.create_unit_cube(MPI.COMM_SELF, 1, 1, 1)
    # u = (F - I) X is linear, so P1 represents it exactly and grad u = F - I in every cell.
    u = fem.Function(fem.VectorFunctionSpace(m, ("CG", 1)))
    u.interpolate(lambda X: (Fnum - np.eye(3)) @ X)
    F = ufl.variable(ufl.Identity(3) + ufl.grad(u))
    W = strain_energy(F, iso, vol, [(f, ufl.as_vector(a.tolist())) for f, a in fibers])
    sigma = ufl.diff(W, F) * F.T / ufl.det(F)
    expr = fem.Expression(sigma, np.array([[0.25, 0.25, 0.25]]))
    return expr.eval(np.array([0], dtype=np.int32)).reshape(3, 3)


def closed_form_cauchy(Fnum, iso, vol, fibers):
    J = np.linalg.det(Fnum)
    bbar = J ** (-2 / 3) * Fnum @ Fnum.T
    W1 = float(iso.dpsi_np(np.trace(bbar) - 3.0))
    sigma = 2 / J * W1 * (bbar - np.trace(bbar) / 3 * np.eye(3)) + float(vol.dU_np(J)) * np.eye(3)
    for f, a in fibers:
        fa = Fnum @ a
        sigma += 2 / J * float(f.dpsi_np(fa @ fa)) * np.outer(fa, fa)
    return sigma


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("deformation", ["uniaxial", "equibiaxial", "simple_shear"])
@pytest.mark.parametrize("with_fiber", [False, True])
def test_homogeneous_stress_matches_closed_form(law, deformation, with_fiber):
    iso = LAWS[law]
    vol = Volumetric(kappa_MPa=50 * iso.mu0)
    a0 = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)  # stretched in all three deformations
    fibers = [(Fiber(E_MPa=2.0), a0)] if with_fiber else []
    Fnum = deformations()[deformation]
    s_ufl = ufl_cauchy(Fnum, iso, vol, fibers)
    s_ref = closed_form_cauchy(Fnum, iso, vol, fibers)
    assert np.linalg.norm(s_ufl - s_ref) <= 1e-8 * np.linalg.norm(s_ref)


def test_fiber_is_inactive_in_compression():
    iso, vol = NeoHookean(mu_MPa=0.1), Volumetric(kappa_MPa=10.0)
    F = np.diag([0.8, 1.1, 1.12])  # the fiber along x is shortened
    with_f = ufl_cauchy(F, iso, vol, [(Fiber(E_MPa=100.0), np.array([1.0, 0.0, 0.0]))])
    without = ufl_cauchy(F, iso, vol, [])
    assert np.array_equal(with_f, without)


@pytest.mark.parametrize("I4", [0.98, 1.0004, 1.0009, 1.0011, 1.05])
def test_fiber_toe_stress_matches_closed_form(I4):
    """A tension-only family with a toe of width d = 1e-3 in I4 - 1, stretched along its direction
    into compression, inside the toe, just either side of its end, and well beyond: the UFL
    energy's stress equals the closed form E/4 r(I4 - 1) of materials.laws.Fiber."""
    iso, vol = NeoHookean(mu_MPa=0.1), Volumetric(kappa_MPa=10.0)
    fiber = (Fiber(E_MPa=100.0, toe_I4=1e-3), np.array([1.0, 0.0, 0.0]))
    F = np.diag([np.sqrt(I4), 1.0, 1.0])
    s_ufl = ufl_cauchy(F, iso, vol, [fiber])
    s_ref = closed_form_cauchy(F, iso, vol, [fiber])
    assert np.linalg.norm(s_ufl - s_ref) <= 1e-10 * np.linalg.norm(s_ref)


def test_fiber_toe_is_c1_in_stress_and_approaches_the_sharp_law():
    """dW/dI4 is continuous with a continuous slope at both ends of the toe (0 and d), is zero in
    compression, and taut threads carry E d / 8 less than the sharp law's E/4 (I4 - 1)."""
    E, d = 100.0, 1e-3
    toe, sharp = Fiber(E_MPa=E, toe_I4=d), Fiber(E_MPa=E)
    h = 1e-9
    for x0 in (0.0, d):
        lo, mid, hi = toe.dpsi_np(1 + x0 - h), toe.dpsi_np(1 + x0), toe.dpsi_np(1 + x0 + h)
        assert abs(hi - lo) < 1e-6 * E * d  # the stress is continuous
        slope_lo, slope_hi = (mid - lo) / h, (hi - mid) / h
        assert abs(slope_hi - slope_lo) < 1e-3 * E / 4  # and so is its derivative (W is C^2)
    assert toe.dpsi_np(0.99) == 0.0
    for x in (0.01, 0.1):
        assert sharp.dpsi_np(1 + x) - toe.dpsi_np(1 + x) == pytest.approx(E * d / 8, rel=1e-9)


@pytest.mark.parametrize("d", [0.0, 1e-3])
@pytest.mark.parametrize("I4", [0.98, 1.0, 1.0004, 1.0011, 1.05])
def test_slack_continuation_blends_the_whole_toe_law(I4, d):
    """A toe family in the first step's slack continuation is s w + (1 - s) W_toe: at s = 1 the
    linear thread E/8 (I4 - 1)^2 on both sides of I4 = 1 (no jump in the tangent at the
    reference state, where the continuation starts), at s = 0 the toe law exactly (the recorded
    states), at s = 1/2 their mean; d = 0, the sharp law, is s w in compression and w in tension."""
    m = mesh.create_unit_cube(MPI.COMM_SELF, 1, 1, 1)
    E = 100.0
    i4, s = fem.Constant(m, PETSc.ScalarType(I4)), fem.Constant(m, PETSc.ScalarType(0.0))
    expr = fem.Expression(Fiber(E_MPa=E, toe_I4=d).psi(i4, s), np.array([[0.25, 0.25, 0.25]]))
    x = I4 - 1.0
    toe = 0.0 if x < 0 or (x == 0 and d > 0) else E * x ** 3 / (24 * d) if x < d else \
        E / 8 * x ** 2 - E / 8 * d * x + E / 24 * d ** 2
    for sv, ref in ((1.0, E / 8 * x ** 2), (0.0, toe), (0.5, 0.5 * (E / 8 * x ** 2 + toe))):
        s.value = sv
        assert float(expr.eval(np.array([0], dtype=np.int32)).ravel()[0]) == pytest.approx(ref, rel=1e-12, abs=1e-18)


def test_power_law_energy_reproduces_uniaxial_law():
    """Incompressible uniaxial nominal stress P = dW/dlam of the *energy* (by central
    differences of psi_iso, independent of the fit's own algebra) vs the raw law."""
    names = [f"{src}_{m}" for src in ("datasheet", "marechal2021") for m in ("ecoflex_0030", "dragon_skin_10",
                                                                             "dragon_skin_20")]
    for name in names:
        law = law_from_preset(name)
        eps = np.linspace(5 * law.eps_reg, 1.5, 300)
        lam = 1 + eps
        h = 1e-6
        W = lambda l, law=law: law.psi_iso(l ** 2 + 2 / l)  # noqa: E731
        P = (W(lam + h) - W(lam - h)) / (2 * h)
        raw = law.raw_stress(eps)
        assert np.max(np.abs(P / raw - 1)) < 0.01, name
        # finite tangent at the reference state: mu0 = 2 W'(0) is finite and positive
        assert 0 < law.mu0 < 1.0
        # and the energy is smooth there: the uniaxial tangent dP/dlam at lam = 1 is 3 mu0
        P0 = (W(1 + 2 * h) - 2 * W(1 + h) + W(1.0)) / h ** 2
        assert P0 == pytest.approx(3 * law.mu0, rel=1e-2)


def test_datasheet_presets_pass_through_datasheet_points():
    from materials.fit import datasheet_points

    sheet = {"ecoflex_0030": (10, 200, 900), "dragon_skin_10": (22, 475, 1000), "dragon_skin_20": (49, 550, 620)}
    for name, pts in sheet.items():
        p = presets()["datasheet_" + name]
        strain, stress = datasheet_points(*pts)
        model = p["a_kPa"] * strain ** p["b"] + p["c_kPa"] * strain ** p["d"]
        np.testing.assert_allclose(model, stress, rtol=1e-4)


def test_fit_tools_recover_known_parameters():
    from materials.fit import fit_power_law, fit_yeoh

    eps = np.linspace(0.05, 2.0, 40)
    stress = 120 * eps ** 0.6 + 4 * eps ** 2.5
    p = fit_power_law(eps, stress)
    assert p["a_kPa"] == pytest.approx(120, rel=1e-4) and p["b"] == pytest.approx(0.6, rel=1e-4)
    assert p["c_kPa"] == pytest.approx(4, rel=1e-3) and p["d"] == pytest.approx(2.5, rel=1e-4)
    C = [0.1, -0.01, 0.002]
    lam = 1 + eps
    x = lam ** 2 + 2 / lam - 3
    P = 2 * (lam - lam ** -2) * (C[0] + 2 * C[1] * x + 3 * C[2] * x ** 2) * 1e3
    np.testing.assert_allclose(fit_yeoh(eps, P, 3)["C_MPa"], C, rtol=1e-8)


def test_fit_cli_on_a_csv(tmp_path):
    from materials.fit import main

    eps = np.linspace(0.05, 1.5, 20)
    csv = tmp_path / "curve.csv"
    np.savetxt(csv, np.c_[eps, 100 * eps ** 0.8 + 3 * eps ** 3], delimiter=",", header="strain,stress_kPa")
    assert main(["power_law", str(csv), "--b", "0.8", "--d", "3"]) == 0
    assert main(["power_law", str(tmp_path / "missing.csv")]) == 2


@pytest.mark.parametrize("bad", [
    lambda: NeoHookean(mu_MPa=-0.1),
    lambda: Yeoh(C_MPa=(-0.1, 0.0)),
    lambda: Yeoh(C_MPa=()),
    lambda: PowerLaw(a_kPa=100, b=1.2, c_kPa=1, d=3),
    lambda: PowerLaw(a_kPa=100, b=0.8, c_kPa=1, d=0.5),
    lambda: Volumetric(kappa_MPa=0.0),
    lambda: Fiber(E_MPa=float("nan")),
])
def test_bad_parameters_are_rejected(bad):
    with pytest.raises(MaterialError):
        bad()


def test_unknown_preset_is_rejected():
    with pytest.raises(MaterialError, match="unknown material preset 'dragon_skin_99'"):
        law_from_preset("dragon_skin_99")


def _relative_cost(f: dict, e: np.ndarray, s: np.ndarray) -> float:
    """The power-law fit's objective: the sum of squared relative stress errors."""
    r = (f["a_kPa"] * e ** f["b"] + f["c_kPa"] * e ** f["d"]) / s - 1.0
    return float(r @ r)


@pytest.mark.parametrize("silicone", ["ecoflex_0030", "dragon_skin_10", "dragon_skin_20"])
def test_measured_presets_are_the_fits_of_their_data_files(silicone):
    """marechal2021 presets: refitting the committed data file (strain >= fit_min_strain)
    gives back the preset's constants; and the fitted curve stays within the stated error.

    The power law's four constants are not all fixed by these data: on EcoFlex 00-30 the relative
    least squares has two local optima, the preset's one-term curve (c = 0, d then arbitrary) and
    c = 9.8e-5 kPa at the bound d = 10, 0.056 % lower in cost.  Which one the free fit reaches from
    its start depends on rounding: one machine kind's CI returned the preset, an AMD EPYC kind the
    other.  So for the power law the test holds what the data do fix, on any machine: with the
    preset's exponents, the (convex) non-negative fit of a and c gives back the preset's a and c;
    and the preset's exponents are the optimum of the one- or two-term fit (the free fit finds
    no cost more than 0.1 % below the preset's)."""
    from pathlib import Path

    from materials.fit import fit_power_law, fit_yeoh, read_curve

    for law in ("power_law", "yeoh"):
        name = f"marechal2021_{silicone}" if law == "power_law" else f"marechal2021_yeoh_{silicone}"
        p = presets()[name]
        e, s = read_curve(Path("materials/data") / p["data"])
        keep = e >= p["fit_min_strain"]
        if law == "power_law":
            ek, sk = e[keep], s[keep]
            linear = fit_power_law(ek, sk, b=p["b"], d=p["d"])
            for k in ("a_kPa", "c_kPa"):
                assert linear[k] == pytest.approx(p[k], rel=1e-4, abs=1e-6), (name, k)
            free = fit_power_law(ek, sk)
            assert _relative_cost(free, ek, sk) > (1 - 1e-3) * _relative_cost(p, ek, sk), (name, free)
            if free["c_kPa"] > 1e-6 and p["c_kPa"] > 1e-6:  # both two-term: the same curve
                for k in ("a_kPa", "b", "c_kPa", "d"):
                    assert free[k] == pytest.approx(p[k], rel=1e-4), (name, k)
            model = p["a_kPa"] * e ** p["b"] + p["c_kPa"] * e ** p["d"]
        else:
            fit = fit_yeoh(e[keep], s[keep])
            np.testing.assert_allclose(fit["C_MPa"], p["C_MPa"], rtol=1e-4)
            lam = 1 + e
            x = lam ** 2 + 2 / lam - 3
            model = 2e3 * (lam - lam ** -2) * sum(i * c * x ** (i - 1) for i, c in enumerate(p["C_MPa"], 1))
        assert np.max(np.abs(model[keep] / s[keep] - 1)) < 0.08, name


def test_stress_scale_multiplies_every_stress():
    from materials.laws import scale_law

    for name in ("marechal2021_dragon_skin_10", "marechal2021_yeoh_dragon_skin_10", "yeoh_sylgard184"):
        law = law_from_preset(name)
        x = np.linspace(0.0, 2.0, 9)
        np.testing.assert_allclose(scale_law(law, 1.3).dpsi_np(x), 1.3 * law.dpsi_np(x), rtol=1e-9)
    with pytest.raises(MaterialError, match="stress_scale"):
        scale_law(law, 0.0)


def test_thread_volume_fraction_and_smeared_modulus():
    """A 0.2 mm thread at 0.4 mm lead in a 0.2 mm layer fills pi/8 of it (the paper's wall)."""
    from materials.thread import smeared_modulus_MPa, volume_fraction

    assert volume_fraction(0.2, 0.4, 0.2) == pytest.approx(np.pi / 8, rel=1e-14)
    assert smeared_modulus_MPa(3000.0, 0.2, 0.4, 0.2) == pytest.approx(1178.097, rel=1e-6)
    with pytest.raises(MaterialError, match="lead_mm"):
        volume_fraction(0.2, -0.4, 0.2)
    with pytest.raises(MaterialError, match="packing"):
        volume_fraction(0.2, 0.1, 0.2)
