"""The mixed (u, p) formulation, Taylor-Hood P2/P1 (scene.fidelity.*.formulation = "mixed").

Closed forms: the thick neo-Hookean tube against its 1D radial solution of the same energy
(fem.radial).  At kappa/mu = 1e4 (nu = 0.49995) the displacement P2 element locks (its error
grows 27x from kappa/mu = 100, measured 2.4e-3) while the mixed element keeps the kappa/mu = 100
error (8.6e-6, measured); the Legendre transform U* of the volumetric energy is checked against
U by its defining identities.
"""

import json

import numpy as np
import pytest

from conftest import ROOT, cli


def tube(tmp_path, name: str, formulation: str, kappa_over_mu: float, linear: str = "mumps", extra: str = "",
         wall: str = ""):
    scene = tmp_path / f"{name}.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\nname = "{name}"\n'
                     f'[materials.wall]\nkappa_over_mu = {kappa_over_mu}\n{wall}'
                     f'[fidelity.fast]\nformulation = "{formulation}"\n[solver]\nlinear = "{linear}"\n' + extra)
    out = tmp_path / name
    proc = cli("run", str(scene), "--out", str(out), "--no-render", "--no-fields", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "sidecar.json").read_text()), json.loads((out / "history.json").read_text())["steps"]


def test_conjugate_volumetric_energy_inverts_its_derivative():
    """U*(p) = sup_J [p (J - 1) - U(J)]: J(p) inverts p = U'(J), and U*'(p) = J(p) - 1."""
    from materials.laws import Volumetric

    vol = Volumetric(kappa_MPa=7.0)
    p = np.array([-5.0, -0.3, 0.0, 0.4, 6.0])
    J = vol.J_of_p(p)
    assert np.allclose(vol.dU_np(J), p, rtol=1e-13, atol=1e-13)

    def conj(q):  # the transform evaluated in numpy, the same formula as the UFL one
        k, x = 7.0, q / 7.0
        root = np.sqrt(1 + x * x)
        return q * q / (2 * k) + 0.5 * k * (x * root + np.log(x + root)) - q

    h = 1e-6
    assert np.allclose((conj(p + h) - conj(p - h)) / (2 * h), J - 1.0, rtol=1e-7, atol=1e-9)
    U = 0.25 * 7.0 * (J**2 - 1 - 2 * np.log(J))
    assert np.allclose(conj(p), p * (J - 1) - U, rtol=1e-12, atol=1e-14)  # the sup is attained at J(p)


@pytest.mark.slow
def test_mixed_tube_stays_accurate_where_displacement_locks(tmp_path):
    errors = {}
    for formulation in ("displacement", "mixed"):
        for k in (100.0, 1e4):
            side, steps = tube(tmp_path, f"{formulation}_{k:g}", formulation, k)
            assert steps[-1]["t"] == pytest.approx(1.0)
            errors[formulation, k] = side["error_rel_max"]
    assert side["mesh"]["element"] == "P2-P1 mixed"
    assert errors["mixed", 100.0] < 1.5e-5 and errors["mixed", 1e4] < 1.5e-5
    assert errors["displacement", 1e4] > 10 * errors["displacement", 100.0]  # locking, as measured
    assert errors["displacement", 1e4] > 100 * errors["mixed", 1e4]


def test_mixed_with_the_schur_preconditioner_matches_mumps(tmp_path):
    """The iterative path of the mixed tangent (GMRES on a lower Schur factorization, GAMG on
    the displacement block): the same radial growth as MUMPS to 1e-6, Krylov iterations counted."""
    _, direct = tube(tmp_path, "mumps", "mixed", 100.0)
    side, krylov = tube(tmp_path, "fieldsplit", "mixed", 100.0, linear="gamg")
    assert side["solver"]["petsc_options"]["pc_type"] == "fieldsplit"
    assert krylov[-1]["inner_radius_mm"] == pytest.approx(direct[-1]["inner_radius_mm"], rel=1e-6)
    assert all(s["linear_iterations"] > s["newton_iterations"] for s in krylov)


def test_mixed_reaction_sums_the_constraint_forces_of_the_mixed_space(tmp_path):
    """The force on the x = 0 symmetry plane (the wall's hoop force at its cut) in both
    formulations: the reaction sums R at the plane's DOFs, which in the mixed formulation are
    DOFs of (u, p), not of u alone."""
    # a scene's [[bc]] and [[qoi]] replace those it extends: the tube's, with the cut named
    bc = ('[[bc]]\nname = "cut"\nsurfaces = ["sym_x"]\nfix = ["x"]\n'
          '[[bc]]\nsurfaces = ["sym_y"]\nfix = ["y"]\n[[bc]]\nsurfaces = ["bottom", "top"]\nfix = ["z"]\n')
    qoi = ('[[qoi]]\nname = "inner_radius_mm"\nkind = "mean_radius"\nsurface = "inner"\naxes = "xy"\n'
           '[[qoi]]\nname = "hoop_force_N"\nkind = "reaction"\nbc = "cut"\naxes = "x"\n')
    forces = {}
    for formulation in ("displacement", "mixed"):
        _, steps = tube(tmp_path, f"reaction_{formulation}", formulation, 100.0, extra=bc + qoi)
        forces[formulation] = steps[-1]["hoop_force_N"]
    assert abs(forces["displacement"]) > 1.0
    assert forces["mixed"] == pytest.approx(forces["displacement"], rel=2e-3)


def test_mixed_refuses_what_it_does_not_carry(tmp_path):
    scene = tmp_path / "sphere_volume_mixed.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "sphere_volume.toml"}"\nname = "svm"\n'
                     '[fidelity.fast]\nformulation = "mixed"\n')
    proc = cli("run", str(scene), "--out", str(tmp_path / "r"), "--no-render")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "error: scene.fidelity.*.formulation = 'mixed': a volume-controlled cavity is not supported with it "
        "yet (use 'displacement')"]
    assert not (tmp_path / "r").exists()


def test_mixed_tangent_against_finite_differences(tmp_path):
    """K(w) d against the central difference of R at a finite-strain state with p != 0: an
    inconsistent term (e.g. a sign of U*'' or of p (J - 1)) gives an O(1) error."""
    scene = tmp_path / "tube_mixed.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\nname = "tm"\n'
                     '[fidelity.fast]\nformulation = "mixed"\n')
    proc = cli("check-tangent", str(scene))
    assert proc.returncode == 0, proc.stderr
    err = float(proc.stdout.strip().split()[-1])
    assert err < 1e-7


@pytest.mark.slow
def test_the_formulation_is_chosen_per_material(tmp_path):
    """``[materials.<region>] formulation`` overrides the fidelity's.  A region left on
    "displacement" in a mixed space keeps U(J) in its momentum balance, and its p-rows only
    project U'(J): its displacement must equal the displacement formulation's (to Newton's
    tolerance), and a region set "mixed" in a displacement fidelity must give the mixed answer.
    The tube at kappa/mu = 1e4, where the two differ by 2.4e-3 (the locking above)."""
    plain, plain_steps = tube(tmp_path, "plain", "displacement", 1e4)
    mixed, mixed_steps = tube(tmp_path, "mixed", "mixed", 1e4)
    wall_plain, wall_plain_steps = tube(tmp_path, "wall_plain", "mixed", 1e4,
                                        wall='formulation = "displacement"\n')
    wall_mixed, wall_mixed_steps = tube(tmp_path, "wall_mixed", "displacement", 1e4,
                                        wall='formulation = "mixed"\n')
    assert wall_plain["mesh"]["element"] == "P2-P1 mixed (wall: displacement)"
    assert wall_mixed["mesh"]["element"] == "P2-P1 mixed"
    r = {k: s[-1]["inner_radius_mm"] for k, s in (("plain", plain_steps), ("mixed", mixed_steps),
                                                   ("wall_plain", wall_plain_steps), ("wall_mixed", wall_mixed_steps))}
    assert abs(r["plain"] / r["mixed"] - 1) > 1e-3  # the two formulations differ here
    assert r["wall_plain"] == pytest.approx(r["plain"], rel=1e-8)
    assert r["wall_mixed"] == pytest.approx(r["mixed"], rel=1e-10)
