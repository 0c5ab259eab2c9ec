"""The scaling probe and make scaling's pipeline (studies/scaling.py) on small tubes."""

import json

import pytest

from fem.launch import run_fem
from studies.scaling import crossover, fit_power

# the actuator's tangent as the solver studies probe it: its P2 tetrahedral preset (the free scenes'
# fast is serendipity bricks, which take MUMPS only)
FIDELITY = {"cases/bending/8-10-16_dragon_skin_10_free.toml": ("--fidelity", "fast_tet"),
            "cases/cuff/base_cycle.toml": ()}


def _quick_study(module: str, tmp_path):
    """``python -m studies.MODULE --quick`` into tmp_path/scaling; that folder, once it succeeded."""
    import subprocess
    import sys

    from fem.launch import ROOT, fem_env

    out = tmp_path / "scaling"
    done = subprocess.run([sys.executable, "-m", f"studies.{module}", "--quick", "--out", str(out)], cwd=ROOT,
                          env=fem_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return out


def test_power_fit_and_crossover_recover_made_up_laws():
    n = [1e4, 3e4, 1e5]
    mumps = fit_power(n, [2e-8 * x**1.6 for x in n])
    gamg = fit_power(n, [3e-5 * x**1.0 for x in n])
    assert mumps["p"] == pytest.approx(1.6) and gamg["c"] == pytest.approx(3e-5)
    # 2e-8 N^1.6 = 3e-5 N  <=>  N = (1500)^(1/0.6)
    assert crossover(mumps, gamg) == pytest.approx(1500 ** (1 / 0.6), rel=1e-9)
    assert crossover(gamg, mumps) is None


@pytest.mark.mpi
def test_gamg_and_mumps_solve_the_same_tangent(tmp_path):
    """One tangent solve of the tube (5,772 DOFs) by both paths on 2 ranks: the same energy
    du . R to 1e-6 (GAMG is stopped at 1e-8 of the true residual), and GAMG reports its
    Krylov iterations; a bad solver name is one line and exit 2."""
    recs = {}
    for solver in ("mumps", "gamg"):
        path = tmp_path / f"{solver}.json"
        proc = run_fem("cases/tube_neohooke.toml", "--mesh-size-mm", "1.6", "--solver", solver, "--json", str(path),
                       ranks=2, module="fem.linear_probe")
        assert proc.returncode == 0, proc.stderr
        recs[solver] = json.loads(path.read_text())
    assert recs["mumps"]["dofs"] == recs["gamg"]["dofs"] == 5772
    assert recs["gamg"]["energy_Nmm"] == pytest.approx(recs["mumps"]["energy_Nmm"], rel=1e-6)
    assert recs["gamg"]["converged"] and 1 < recs["gamg"]["krylov_iterations"] < 300
    assert recs["gamg"]["residual_rel"] <= 1e-8
    assert recs["mumps"]["solver_MiB_sum"] > 0
    proc = run_fem("cases/tube_neohooke.toml", "--mesh-size-mm", "1.6", "--solver", "ilu", module="fem.linear_probe")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["error: --solver 'ilu': must be mumps, gamg or bddc"]


@pytest.mark.mpi
def test_bddc_subdomain_matrices_sum_to_the_tangent_and_solve_it(tmp_path):
    """The bending actuator's tangent (13,593 DOFs) as two subdomain matrices (fem.matis): K x
    equals the assembled matrix's to rounding, so the ghost-cell restriction and the split
    Dirichlet diagonal lose nothing; BDDC then converges (GAMG does not, on this tangent) to
    MUMPS's energy du . R within 1e-5.  With deluxe scaling it took 22-24 iterations on two
    subdomains (four runs whose counts were recorded); with the multiplicity scaling it took
    39-47, which the bound of 32 rejects."""
    case = "cases/bending/8-10-16_dragon_skin_10_free.toml"
    recs = {}
    for solver in ("mumps", "bddc"):
        path = tmp_path / f"{solver}.json"
        proc = run_fem(case, "--mesh-size-mm", "4", "--solver", solver, "--json", str(path), *FIDELITY[case],
                       ranks=2, module="fem.linear_probe")
        assert proc.returncode == 0, proc.stderr
        recs[solver] = json.loads(path.read_text())
    b = recs["bddc"]
    assert b["matis_vs_aij_rel"] < 1e-13
    assert b["converged"] and b["krylov_iterations"] < 32 and b["residual_rel"] < 1e-6
    assert b["energy_Nmm"] == pytest.approx(recs["mumps"]["energy_Nmm"], rel=1e-5)


@pytest.mark.mpi
def test_bddc_on_eight_subdomains_of_the_actuator_converges_every_run(tmp_path):
    """The actuator at 4 mm on 8 subdomains (oversubscribed), twice.  With classical Gram-Schmidt
    unrefined (PETSc's default) the basis lost its orthogonality here: FGMRES stagnated at a true
    residual of 2e-7 and took 85, 96, 131, 214, 254, 284, 300 and 300 iterations in eight runs
    (300 = not converged), so two runs both under 100 had odds of about 1 in 16.  With the
    refinement of fem.petsc_options.bddc_options both take 66.  The energy du . R against MUMPS's
    on 2 ranks: 1e-5, as on 2 subdomains."""
    case = "cases/bending/8-10-16_dragon_skin_10_free.toml"
    recs = []
    for i, (solver, ranks) in enumerate((("mumps", 2), ("bddc", 8), ("bddc", 8))):
        path = tmp_path / f"{i}.json"
        proc = run_fem(case, "--mesh-size-mm", "4", "--solver", solver, "--json", str(path), *FIDELITY[case],
                       ranks=ranks, module="fem.linear_probe")
        assert proc.returncode == 0, proc.stderr
        recs.append(json.loads(path.read_text()))
    m, *b = recs
    assert all(r["converged"] and r["krylov_iterations"] < 100 and r["residual_rel"] < 1e-6 for r in b)
    assert abs(b[0]["krylov_iterations"] - b[1]["krylov_iterations"]) <= 5
    assert all(r["energy_Nmm"] == pytest.approx(m["energy_Nmm"], rel=1e-5) for r in b)


@pytest.mark.mpi
def test_memory_estimates_read_the_memory_measured_on_both_families(tmp_path):
    """What linear = "auto" reads against the resident growth of the solve: MUMPS's analysis of the
    tangent on 1 and 2 ranks, and its analysis of BDDC's subdomain factorizations on 2, each within
    0.7-1.3x on the actuator and the cuff chamber (measured 0.8-1.03x here).  On 1 rank the
    analysis once took PETSc's natural ordering (3.1x the memory on the cuff chamber at 2 mm); the
    actuator's BDDC fit reads the cuff chamber at 4 mm 1.66x."""
    for case in ("cases/bending/8-10-16_dragon_skin_10_free.toml", "cases/cuff/base_cycle.toml"):
        for solver, ranks, key in (("mumps", 1, "mumps_estimate_MiB_sum"), ("mumps", 2, "mumps_estimate_MiB_sum"),
                                   ("bddc", 2, "bddc_estimate_MiB_sum")):
            path = tmp_path / f"{solver}{ranks}.json"
            proc = run_fem(case, "--mesh-size-mm", "4", "--solver", solver, "--json", str(path), *FIDELITY[case],
                           ranks=ranks, module="fem.linear_probe")
            assert proc.returncode == 0, proc.stderr
            rec = json.loads(path.read_text())
            ratio = rec[key] / rec["solver_MiB_sum"]
            assert 0.7 < ratio < 1.3, (case, solver, ranks, rec[key], rec["solver_MiB_sum"])


@pytest.mark.mpi
def test_quick_scaling_writes_its_record(tmp_path):
    out = _quick_study("scaling", tmp_path)
    rows = json.loads((out / "linear_series.json").read_text())
    assert [(r["solver"], r["dofs"]) for r in rows] == [("mumps", 5772), ("gamg", 5772), ("mumps", 11040),
                                                         ("gamg", 11040)]
    strong = json.loads((out / "strong.json").read_text())
    assert {r["solver"] for r in strong} == {"mumps", "gamg"} and all(r["converged"] for r in strong)
    proj = json.loads((out / "projection.json").read_text())
    assert proj["label"].startswith("PROJECTION") and proj["fits"]["tube"]["gamg_converged_sizes"] == 2
    assert (out / "scaling.png").stat().st_size > 10_000 and "| tube | gamg |" in (out / "summary.md").read_text()


def test_auto_chooses_by_the_memory_each_solver_would_need():
    from fem.petsc_options import choose_linear, mumps_memory_MiB, solver_memory_MiB

    need = mumps_memory_MiB(1_000_000)  # 1e6 P2 DOFs on 2 ranks: about 33 GiB by the actuator's measured fit
    assert 20 * 1024 < need < 50 * 1024
    assert choose_linear(1_000_000, available_MiB=2 * need)[0] == "mumps"
    solver, why = choose_linear(1_000_000, available_MiB=need)  # 80 % of it is not enough, nor is BDDC's more
    assert solver == "gamg" and why.startswith("auto: GAMG, MUMPS would need about") and "BDDC about" in why
    # MUMPS's sum grows with the ranks, BDDC's hardly: on 256 ranks BDDC fits where MUMPS does not
    m, b = mumps_memory_MiB(1_000_000, 256), solver_memory_MiB("bddc", 1_000_000, 256)
    assert b < 0.8 * m and solver_memory_MiB("bddc", 1_000_000, 2) > need
    assert choose_linear(1_000_000, available_MiB=m, ranks=256)[0] == "bddc"
    # ... but not for a mixed tangent, nor on one rank (one subdomain is one LU)
    assert choose_linear(1_000_000, available_MiB=m, ranks=256, mixed=True)[0] == "gamg"
    assert choose_linear(1_000_000, available_MiB=mumps_memory_MiB(1_000_000, 1), ranks=1)[0] == "gamg"
    # a run passes MUMPS's analysis estimate, which replaces the fit: the cuff chamber at 868,941 DOFs was
    # estimated at 16.8 GiB (17.1 measured) where the actuator's fit says 31 GiB
    solver, why = choose_linear(868_941, available_MiB=23 * 1024, mumps_MiB=16.8 * 1024)
    assert solver == "mumps" and why == "auto: MUMPS, its analysis-estimated 16.8 GiB fits in 18.4 GiB"
    assert choose_linear(868_941, available_MiB=23 * 1024)[0] == "gamg"
    assert choose_linear(1_000, available_MiB=23 * 1024, mumps_MiB=19 * 1024)[0] != "mumps"  # the estimate rules
    # BDDC's estimate is asked for only where MUMPS does not fit; the cuff chamber at 868,941 DOFs took 15.5 GiB
    # with BDDC, where the actuator's fit says 48 GiB: with 20 GiB (16 usable) BDDC, not GAMG
    asked = []

    def bddc_estimate() -> float:
        asked.append(1)
        return 15.0 * 1024

    assert choose_linear(868_941, available_MiB=23 * 1024, mumps_MiB=16.8 * 1024, bddc_MiB=bddc_estimate)[0] == "mumps"
    assert not asked
    solver, why = choose_linear(868_941, available_MiB=20 * 1024, mumps_MiB=16.8 * 1024, bddc_MiB=bddc_estimate)
    assert solver == "bddc" and asked and why.startswith("auto: BDDC on 2 subdomains (15.0 GiB analysis-estimated)")
    assert choose_linear(868_941, available_MiB=20 * 1024, mumps_MiB=16.8 * 1024)[0] == "gamg"


def test_memory_fit_recovers_a_made_up_law_and_refuses_too_few_points():
    from studies.bddc_study import fit_memory

    pts = [{"dofs": n, "ranks": p, "solver_MiB_sum": 3e-4 * n**1.4 * p**0.05} for n in (8e4, 2e5) for p in (2, 4, 8)]
    f = fit_memory(pts)
    assert f["a"] == pytest.approx(1.4) and f["b"] == pytest.approx(0.05) and f["c"] == pytest.approx(3e-4)
    assert f["max_abs_residual"] < 1e-9
    assert fit_memory([r for r in pts if r["ranks"] == 2]) is None  # one rank count: b is not fixed


def test_projection_fits_mumps_over_the_large_rows_when_there_are_some(tmp_path):
    """make scaling-large's MUMPS rows join the family's series: its MUMPS fits then run over the
    largest three sizes of both (made-up laws: the series N^1.1, the large rows N^1.7)."""
    from studies.scaling import large_mumps_rows, projection

    rows = [{"family": "cuff_chamber", "solver": "mumps", "dofs": n, "linear_s": 1e-5 * n**1.1,
             "solver_MiB_sum": 4e-3 * n**1.07} for n in (8_000, 25_000, 87_000)]
    assert large_mumps_rows(tmp_path) == []
    (tmp_path / "bddc_large.json").write_text(json.dumps({"rows": [
        {"family": "cuff_chamber", "ranks": 2, "dofs": n, "mumps_linear_s_np2": 4.7e-9 * n**1.7,
         "mumps_MiB_np2": 1e-3 * n**1.2} for n in (226_000, 506_000, 869_000)]}))
    large = large_mumps_rows(tmp_path)
    assert [r["dofs"] for r in large] == [226_000, 506_000, 869_000]
    before = projection(rows, [], [])["fits"]["cuff_chamber"]
    after = projection(rows, [], [], large)["fits"]["cuff_chamber"]
    assert before["mumps_time_s"]["p"] == pytest.approx(1.1) and before["mumps_time_s"]["range_dofs"] == [8_000, 87_000]
    assert after["mumps_time_s"]["p"] == pytest.approx(1.7) and after["mumps_memory_MiB"]["p"] == pytest.approx(1.2)
    assert after["mumps_time_s"]["range_dofs"] == [226_000, 869_000]
    assert after["mumps_points_from"] == ["bddc_large.json", "linear_series.json"]


def test_crossover_of_two_made_up_time_laws_is_where_they_are_equal():
    from studies.bddc_study import crossover

    # BDDC 1e-4 N^1.3 s, MUMPS 1e-7 N^2 s: equal at N* = (1e-4 / 1e-7)^(1 / 0.7) = 19,307
    rows = [{"family": "f", "ranks": 2, "converged": True, "dofs": n, "linear_s": 1e-4 * n**1.3,
             "mumps_linear_s_np2": 1e-7 * n**2} for n in (5e3, 1e4, 3e4, 6e4)]
    c = crossover(rows)["f"]
    assert c["crossover_dofs"] == pytest.approx(1000 ** (1 / 0.7)) and c["measured"]
    assert c["bddc"]["range_dofs"] == [1e4, 6e4]  # the largest three only
    # MUMPS growing no faster: no crossover ahead; a non-converged row is not fitted
    slow = [dict(r, mumps_linear_s_np2=1e-3 * r["dofs"]) for r in rows]
    assert crossover(slow)["f"]["crossover_dofs"] is None
    assert crossover([dict(rows[0], converged=False), rows[1]])["f"] is None


def test_auto_on_a_small_scene_runs_mumps_and_says_so(tmp_path):
    from conftest import ROOT, cli

    scene = tmp_path / "tube_auto.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\nname = "tube_auto"\n'
                     '[solver]\nlinear = "auto"\n')
    proc = cli("run", str(scene), "--out", str(tmp_path / "r"), "--no-render", "--no-fields", "--quiet")
    assert proc.returncode == 0, proc.stderr
    side = json.loads((tmp_path / "r" / "sidecar.json").read_text())
    est = side["solver"]["mumps_estimate_MiB"]  # MUMPS's analysis of the first tangent (fem.mumps_memory)
    assert side["solver"]["linear_choice"].startswith(f"auto: MUMPS, its analysis-estimated {est / 1024:.1f} GiB")
    assert 0 < est < side["memory"]["peak_rss_MiB_sum"]
    assert side["solver"]["petsc_options"]["pc_factor_mat_solver_type"] == "mumps"
    assert side["memory"]["peak_rss_MiB_sum"] > 0


def test_diagnosis_variant_changes_only_what_it_says(tmp_path):
    """The diagnosis's overlay of the actuator: every material at kappa/mu = 3 and without fiber
    families; the geometry and the loads are the case's."""
    from fem.scene import load_scene
    from materials.resolve import resolve_material
    from studies.gamg_diagnosis import kappa_over_mu_range, variant_scene

    case = "cases/bending/8-10-16_dragon_skin_10_free.toml"
    assert variant_scene(case, "as shipped", None, True, tmp_path) == case
    assert kappa_over_mu_range(case) == [100.0, 100.0]
    path = variant_scene(case, "no fibers, kappa/mu 3", 3.0, False, tmp_path)
    base, var = load_scene(case), load_scene(path)
    assert var.geometry == base.geometry and var.pressures == base.pressures and var.bcs == base.bcs
    assert set(var.materials) == set(base.materials)
    for name, spec in var.materials.items():
        m = resolve_material(name, spec)
        assert m.fibers == () and m.vol.kappa_MPa == pytest.approx(3.0 * m.iso.mu0, rel=1e-12)
    assert any(resolve_material(n, s).fibers for n, s in base.materials.items())
    # the cuff gives kappa in MPa: the overlay replaces it by kappa/mu
    cuff = variant_scene("cases/cuff/base_cycle.toml", "no fibers, kappa/mu 3", 3.0, False, tmp_path)
    assert kappa_over_mu_range(cuff) == [3.0, 3.0]


@pytest.mark.mpi
def test_quick_gamg_diagnosis_writes_its_record(tmp_path):
    """``studies.gamg_diagnosis --quick``: the actuator at 4 mm (13,593 DOFs) as shipped and in
    its benign variant (no fibers, kappa/mu = 3).  The benign one converges, in fewer than 150
    GMRES iterations, to MUMPS's energy du . R to 1e-6; both rows are in the table."""
    out = _quick_study("gamg_diagnosis", tmp_path)
    rows = {r["variant"]: r for r in json.loads((out / "gamg_diagnosis.json").read_text())}
    assert set(rows) == {"as shipped", "no fibers, kappa/mu 3"}
    assert all(r["dofs"] == 13593 for r in rows.values())
    benign = rows["no fibers, kappa/mu 3"]
    assert benign["converged"] and benign["krylov_iterations"] < 150 and benign["residual_rel"] <= 1e-8
    assert benign["energy_diff_vs_mumps_rel"] < 1e-6
    assert rows["as shipped"]["kappa_over_mu"] == [100.0, 100.0]
    assert "| bending | no fibers, kappa/mu 3 | 3 | 13,593 |" in (out / "gamg_diagnosis.md").read_text()


@pytest.mark.mpi
def test_quick_bddc_study_writes_its_record(tmp_path):
    out = _quick_study("bddc_study", tmp_path)
    (rec,) = json.loads((out / "bddc.json").read_text())
    assert rec["dofs"] == 5772 and rec["converged"] and rec["energy_diff_vs_mumps_rel"] < 1e-6
    assert "| tube | 1.6 | 5,772 | 2 | 1 |" in (out / "bddc.md").read_text()
    # the memory series: the 2-rank row above reused, three more points, both solvers fitted
    mem = json.loads((out / "bddc_memory.json").read_text())
    assert [(r["mesh_size_mm"], r["ranks"]) for r in mem["points"]["bddc"]] == [(2.4, 2), (2.4, 4), (1.6, 2), (1.6, 4)]
    assert mem["points"]["bddc"][2]["solver_MiB_sum"] == rec["solver_MiB_sum"]
    assert all(mem["fits"][s]["points"] == 4 and 0.5 < mem["fits"][s]["a"] < 2.5 for s in ("mumps", "bddc"))
    assert "## Memory against ranks" in (out / "bddc.md").read_text()


def test_subdomain_tangent_reassembles_the_tangent_at_each_new_state():
    """``SubdomainTangent.assemble`` fills the same MATIS again at every Newton iteration: after the
    state moves, K x on it equals the freshly assembled AIJ tangent's at that state (1 rank), so no
    value of an earlier state survives the reuse of its patterns and matrices."""
    import numpy as np
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc

    from fem.matis import SubdomainTangent
    from fem.problem import build_mechanics
    from geometry import create_mesh

    from helpers import variant

    scene = variant("tube_neohooke", mesh_size_mm=5.0)
    fid = scene.fidelity(None)
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.geometry, fid.mesh_size_mm, fid.geometry_order)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags)
    mech.set_load(0.7)
    dR = fem.form(mech.dR)
    tangent = SubdomainTangent(dR, mech.u.function_space, mech.bcs)
    A = tangent.matrix
    products = []
    for amp in (0.0, 0.08, 0.15):
        mech.u.interpolate(lambda x, a=amp: np.stack([a * x[0] + 0.02 * x[1], a * x[1], 0.01 * x[2]]))
        mech.u.x.scatter_forward()
        assert tangent.assemble() is A
        K = fpetsc.assemble_matrix(dR, mech.bcs)
        K.assemble()
        x = K.createVecRight()
        x.setArray(np.linspace(-1.0, 1.0, x.getLocalSize()))
        y_is, y = K.createVecLeft(), K.createVecLeft()
        A.mult(x, y_is)
        K.mult(x, y)
        products.append(y.norm())
        y_is.axpy(-1.0, y)
        assert y_is.norm() <= 1e-12 * y.norm(), amp
    assert abs(products[2] - products[0]) > 1e-3 * products[0]  # the states' tangents differ


def test_showcase_overlays_change_only_the_solver_the_mesh_and_the_end(tmp_path, monkeypatch):
    from fem.launch import ROOT
    from fem.scene import load_scene
    from studies.showcase import showcase_scene

    monkeypatch.chdir(ROOT)  # the overlays extend the shipped scenes by their repository paths
    tube, cuff, large = (load_scene(showcase_scene(tmp_path, w)) for w in ("tube", "cuff", "cuff_large"))
    base = load_scene(ROOT / "cases" / "cuff" / "base_cycle.toml")
    assert tube.solver.linear == "gamg" and tube.fidelity(None).mesh_size_mm == 0.21
    assert cuff.solver.linear == "bddc" and cuff.fidelity(None).mesh_size_mm == 1.2
    assert cuff.pressures == base.pressures and cuff.materials == base.materials and cuff.bcs == base.bcs
    assert [(s.qoi, s.above) for s in cuff.stop] == [("pressure_mmHg", 119.999)]
    assert large.solver.linear == "bddc" and large.fidelity(None).mesh_size_mm == 0.8 and large.stop == cuff.stop
