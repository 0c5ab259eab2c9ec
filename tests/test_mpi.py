"""Serial and mpirun -n 2 runs of the same scene agree to 1e-6 relative."""

import json

import pytest

from fem.launch import run_fem

from conftest import ROOT, cli


@pytest.mark.mpi
@pytest.mark.parametrize("case", ["tube_neohooke", "tube_fiber", "ring_external"])
def test_one_and_two_ranks_agree(case, tmp_path):
    runs = {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", f"cases/{case}.toml", "--out", str(out), "--no-render", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        runs[ranks] = json.loads((out / "history.json").read_text())["steps"]
        assert json.loads((out / "sidecar.json").read_text())["ranks"] == ranks
    assert len(runs[1]) == len(runs[2])
    for a, b in zip(runs[1], runs[2]):
        assert a["inner_radius_mm"] == pytest.approx(b["inner_radius_mm"], rel=1e-6)
        assert a["newton_iterations"] == b["newton_iterations"]
    if case == "ring_external":  # the stability monitor: SLEPc on the distributed tangent
        scale = max(abs(r["tangent_eigenvalue_min_MPa_mm2"]) for r in runs[1])
        for a, b in zip(runs[1], runs[2]):
            assert abs(a["tangent_eigenvalue_min_MPa_mm2"] - b["tangent_eigenvalue_min_MPa_mm2"]) < 1e-6 * scale
            # the inertia count is global (MUMPS ICNTL(13) = 1), not one rank's share
            assert a["tangent_negative_eigenvalues"] == b["tangent_negative_eigenvalues"]
        crit = [json.loads((tmp_path / f"np{n}" / "sidecar.json").read_text())["stability"]["critical_points"]
                for n in (1, 2)]
        assert len(crit[0]) == len(crit[1]) == 1 and crit[0][0]["t"] == pytest.approx(crit[1][0]["t"], rel=1e-6)


@pytest.mark.mpi
def test_viscous_path_through_the_a10_band_lands_on_the_exact_equilibrium_on_one_and_two_ranks(tmp_path):
    """The tube of tests/test_stability.py with the A10 Yeoh set, whose load stepping alone stops
    at about 0.13 kPa in the unstable band, with the adaptive Kelvin-Voigt regularization
    (fem.loads.ViscousStabilization, eta0 = 1e-3 MPa s over the unit path).  The steps that fail
    in the band switch the viscosity on, the path passes the snap, and at 45 kPa the state is
    settled without viscosity: an equilibrium of the A10 energy.  Against the 1D radial solution
    of that energy at 45 kPa, measured: inner radius 13.624939 against 13.624987 mm (3.5e-6),
    with the viscous force up to 1.37x the load during the snap and 0 at the end.  On 2 ranks the
    failures (and so the viscous path) may differ by round-off, but the settled state must not:
    the same radius to 1e-6."""
    text = (ROOT / "cases" / "tube_neohooke.toml").read_text()
    text = text.replace('law = "neo_hookean"\nmu_MPa = 0.1', 'preset = "yeoh_a10"')
    scene = tmp_path / "tube_a10.toml"
    scene.write_text(text + "\n[solver]\nstabilization_viscosity_MPa_s = 1e-3\n")
    last = {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", str(scene), "--out", str(out), "--no-render", "--no-fields", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        steps = json.loads((out / "history.json").read_text())["steps"]
        last[ranks] = steps[-1]
        assert last[ranks]["pressure_kPa"] == pytest.approx(45.0)
        assert last[ranks]["stabilization_viscosity_MPa_s"] == 0.0 and last[ranks]["stabilization_force_ratio"] == 0.0
        assert max(s["stabilization_force_ratio"] for s in steps) > 1e-2  # the viscosity carried the snap
        assert last[ranks]["error_rel"] < 1e-4
    assert last[1]["inner_radius_mm"] == pytest.approx(last[2]["inner_radius_mm"], rel=1e-6)


@pytest.mark.mpi
def test_bad_input_under_mpi_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(open("cases/tube_neohooke.toml").read().replace("outer_radius_mm = 20.0", "outer_radius_mm = 5.0"))
    proc = cli("run", str(bad), "--out", str(tmp_path / "r"), ranks=2)
    assert proc.returncode == 2
    assert proc.stderr.count("error: ") == 1
    assert not (tmp_path / "r").exists()


@pytest.mark.mpi
def test_four_and_eight_ranks_agree_with_one(tmp_path):
    """The ring (2,979 DOFs, 396 cells) on 1, 4 and 8 ranks, more ranks than cores: the same
    steps, radii and tangent eigenvalues to 1e-6, the same negative-eigenvalue counts (0, then 1
    at the last step), and the same critical pressure."""
    runs, crit = {}, {}
    for ranks in (1, 4, 8):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", "cases/ring_external.toml", "--out", str(out), "--no-render", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        runs[ranks] = json.loads((out / "history.json").read_text())["steps"]
        side = json.loads((out / "sidecar.json").read_text())
        assert side["ranks"] == ranks
        crit[ranks] = side["stability"]["critical_points"][0]["t"]
    scale = max(abs(r["tangent_eigenvalue_min_MPa_mm2"]) for r in runs[1])
    for ranks in (4, 8):
        assert len(runs[ranks]) == len(runs[1])
        for a, b in zip(runs[1], runs[ranks]):
            assert a["inner_radius_mm"] == pytest.approx(b["inner_radius_mm"], rel=1e-6)
            assert abs(a["tangent_eigenvalue_min_MPa_mm2"] - b["tangent_eigenvalue_min_MPa_mm2"]) < 1e-6 * scale
            # the inertia count is global (MUMPS ICNTL(13) = 1), not one rank's share
            assert a["tangent_negative_eigenvalues"] == b["tangent_negative_eigenvalues"]
        assert crit[ranks] == pytest.approx(crit[1], rel=1e-6)


@pytest.mark.mpi
def test_arc_length_one_and_two_ranks_agree(tmp_path):
    """Arc length through the sphere's pressure maximum on 1 and 2 ranks: the same steps,
    loads and radii to 1e-6."""
    scene = tmp_path / "arc.toml"
    scene.write_text('[scene]\nextends = "' + str(ROOT / "cases" / "sphere_pressure_limit.toml") + '"\n'
                     'name = "arc"\n[solver]\ncontinuation = "arc_length"\n'
                     '[[stop]]\nqoi = "inner_radius_mm"\nabove = 18.7\n')
    runs = {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", str(scene), "--out", str(out), "--no-render", "--no-fields", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        runs[ranks] = json.loads((out / "history.json").read_text())["steps"]
    assert len(runs[1]) == len(runs[2]) and max(r["pressure_kPa"] for r in runs[1]) > runs[1][-1]["pressure_kPa"]
    for a, b in zip(runs[1], runs[2]):
        assert a["t"] == pytest.approx(b["t"], rel=1e-6)
        assert a["inner_radius_mm"] == pytest.approx(b["inner_radius_mm"], rel=1e-6)


@pytest.mark.mpi
@pytest.mark.slow
def test_antisymmetric_modes_one_and_two_ranks_agree(tmp_path):
    """The half column with its antisymmetric modes followed (stability_antisymmetric_bc: the
    mirror plane's conditions swapped on the distributed mesh): 1 and 2 ranks give the same
    antisymmetric eigenvalue at every step and the same bifurcation load, to 1e-6."""
    scene = tmp_path / "column_antisym.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "column_euler.toml"}"\nname = "column_antisym"\n'
                     '[solver]\nstability_antisymmetric_bc = "symmetry"\n'
                     '[[stop]]\nqoi = "tangent_eigenvalue_min_antisym_MPa_mm2"\nbelow = 0.0\n')
    runs, crit = {}, {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", str(scene), "--out", str(out), "--no-render", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        runs[ranks] = json.loads((out / "history.json").read_text())["steps"]
        crit[ranks] = json.loads((out / "sidecar.json").read_text())["stability"]["antisymmetric"]["critical_points"]
    key = "tangent_eigenvalue_min_antisym_MPa_mm2"
    scale = max(abs(r[key]) for r in runs[1])
    assert len(runs[1]) == len(runs[2])
    for a, b in zip(runs[1], runs[2]):
        assert abs(a[key] - b[key]) < 1e-6 * scale
    assert len(crit[1]) == len(crit[2]) == 1 and crit[1][0]["t"] == pytest.approx(crit[2][0]["t"], rel=1e-6)


@pytest.mark.mpi
@pytest.mark.parametrize("rank0", ["goes_on", "writes_into_the_removed_folder"])
def test_a_failure_on_one_rank_ends_all_ranks(tmp_path, rank0):
    """An error raised on rank 1 alone, at the end of a run, while rank 0 goes on into the
    collective writes.  Without the abort the job hung there (measured: killed by the 120 s
    timeout); with it, every rank ends at once with one line naming the rank.  Rank 1 removes
    the partial folder before it ends the job; a rank 0 that writes into it first then fails as
    well (FileNotFoundError), and that consequence must not add a second line (it did, now and
    then, before: a race with the abort)."""
    import subprocess
    import sys
    import time

    from fem.launch import fem_env

    wait = rank0 == "writes_into_the_removed_folder"
    inject = tmp_path / "fail_on_rank1.py"
    inject.write_text(
        "import os, sys, time\n"
        "from mpi4py import MPI\n"
        "import fem.output as out\n"
        "write = out.ResultFolder.write_history\n"
        "def failing(self, rows, units):\n"
        "    if MPI.COMM_WORLD.rank == 1:\n"
        "        raise OSError('injected on rank 1')\n"
        "    t0 = time.time()\n"
        f"    while {wait} and os.path.exists(self.path) and time.time() - t0 < 30:\n"
        "        time.sleep(0.001)\n"
        "    return write(self, rows, units)\n"
        "out.ResultFolder.write_history = failing\n"
        "from fem.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n")
    result = tmp_path / "r"
    t0 = time.perf_counter()
    proc = subprocess.run(["mpirun", "-n", "2", sys.executable, str(inject), "run", "cases/ring_external.toml",
                           "--out", str(result), "--no-render", "--quiet"], cwd=ROOT, env=fem_env(),
                          capture_output=True, text=True, timeout=120)
    elapsed = time.perf_counter() - t0
    assert proc.returncode != 0
    ours = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert len(ours) == 1 and ours[0].startswith("error: rank 1 of 2: OSError: injected on rank 1"), proc.stderr
    log = ours[0].split("traceback in ", 1)[1].split(")", 1)[0]
    assert "write_history" in open(log).read()
    assert elapsed < 60, f"the job took {elapsed:.0f} s to end"
    assert not result.exists()  # never a result; the next run on --out removes any partial folder


@pytest.mark.mpi
@pytest.mark.slow
def test_iterative_path_agrees_over_ranks_and_with_mumps(tmp_path):
    """The tube with [solver] linear = "gamg" on 1, 2, 4 and 8 ranks (GAMG aggregates per rank,
    so its iterates differ with the partition; Newton still converges to the same state): the
    final inner radius agrees over the ranks and with MUMPS to 1e-6, and every step is reached."""
    scene = tmp_path / "tube_gamg.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\nname = "tube_gamg"\n'
                     '[solver]\nlinear = "gamg"\n')
    final = {}
    for ranks in (1, 2, 4, 8):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", str(scene), "--out", str(out), "--no-render", "--no-fields", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        steps = json.loads((out / "history.json").read_text())["steps"]
        assert steps[-1]["t"] == pytest.approx(1.0)
        assert all(s["linear_iterations"] >= s["newton_iterations"] for s in steps)  # Krylov, not LU
        final[ranks] = steps[-1]["inner_radius_mm"]
    proc = cli("run", "cases/tube_neohooke.toml", "--out", str(tmp_path / "mumps"), "--no-render", "--no-fields",
               "--quiet")
    mumps = json.loads((tmp_path / "mumps" / "history.json").read_text())["steps"][-1]["inner_radius_mm"]
    for ranks, r in final.items():
        assert r == pytest.approx(mumps, rel=1e-6), ranks


@pytest.mark.mpi
def test_skin_pressure_one_and_two_ranks_agree(tmp_path):
    """The cuff on a leg (coarse): the pressure recovered across the interior interface facets,
    some on the partition boundary with their skin cell a ghost, agrees over 1 and 2 ranks to
    1e-6 (mean, peak, sensor patch, strap), and so do the interface CSV's rows."""
    runs, fields = {}, {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", "cases/cuff/leg_chamber_sylgard184.toml", "--fidelity", "coarse", "--out", str(out),
                   "--no-render", "--no-fields", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        runs[ranks] = json.loads((out / "history.json").read_text())["steps"]
        rows = [line.split(",") for line in (out / "interface_skin_contact.csv").read_text().splitlines()[1:]]
        fields[ranks] = sorted(tuple(round(float(v), 6) for v in r[:3]) + (float(r[7]),) for r in rows)
    assert len(runs[1]) == len(runs[2])
    for a, b in zip(runs[1], runs[2]):
        for key in ("skin_mean_kPa", "skin_peak_kPa", "sensor_kPa", "strap_mean_kPa", "skin_force_N"):
            assert a[key] == pytest.approx(b[key], rel=1e-6), key
    assert len(fields[1]) == len(fields[2]) > 20  # 42 facets at 16 mm
    for a, b in zip(fields[1], fields[2]):
        assert a[:3] == b[:3] and a[3] == pytest.approx(b[3], rel=1e-6, abs=1e-9)


@pytest.mark.mpi
@pytest.mark.slow
def test_bddc_newton_agrees_over_ranks_and_with_mumps(tmp_path):
    """The bending actuator (fast, the first two load steps, 18 Newton iterations) with [solver]
    linear = "bddc" on 1, 2, 4 and 8 ranks, one subdomain per rank: every tip angle agrees with
    MUMPS's to 1e-6.  Each Newton iteration sets BDDC up again on the new tangent; before the
    corner coordinates were handed to it again at each set-up, the second tangent on 4
    subdomains did not converge in 300 FGMRES iterations.  Measured: 1 / 30 / 45 FGMRES
    iterations per Newton iteration on 1 / 4 / 8 subdomains (one subdomain is an exact solve)."""
    case = ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_free.toml"
    scenes = {}
    for linear in ("mumps", "bddc"):
        scenes[linear] = tmp_path / f"{linear}.toml"
        # the tetrahedral fast: BDDC builds its corners from nodal coordinates (not the bricks' moments)
        scenes[linear].write_text(f'[scene]\nextends = "{case}"\nname = "short_{linear}"\nfidelity = "fast_tet"\n'
                                  f'[solver]\nlinear = "{linear}"\n[[stop]]\nqoi = "tip_angle_deg"\nabove = 5.0\n')

    def steps(linear, ranks):
        out = tmp_path / f"{linear}{ranks}"
        proc = cli("run", str(scenes[linear]), "--out", str(out), "--no-render", "--no-fields", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        return json.loads((out / "history.json").read_text())["steps"]

    mumps = steps("mumps", 2)
    assert len(mumps) == 2
    for ranks in (1, 2, 4, 8):
        run = steps("bddc", ranks)
        assert len(run) == len(mumps), ranks
        for a, b in zip(run, mumps):
            assert a["tip_angle_deg"] == pytest.approx(b["tip_angle_deg"], rel=1e-6), ranks
        newton = sum(s["newton_iterations"] for s in run)
        krylov = sum(s["linear_iterations"] for s in run)
        assert (krylov == newton) if ranks == 1 else (newton < krylov <= 80 * newton), (ranks, newton, krylov)


@pytest.mark.mpi
@pytest.mark.slow
def test_auto_takes_bddc_where_only_its_memory_fits(tmp_path):
    """[solver] linear = "auto" on the tube (5,772 DOFs), 8 ranks.  With the node's memory given
    (SPA_NODE_MEMORY_MIB) as plenty it takes MUMPS and records MUMPS's analysis estimate; with it
    between that estimate and BDDC's (the probe's, from MUMPS's analysis of the subdomain
    factorizations) it chooses BDDC, records the same BDDC estimate, says so in the sidecar, and
    ends at MUMPS's inner radius to 1e-6.  A node memory that is not a number is refused with one
    line naming the variable."""
    from fem.petsc_options import AUTO_MEMORY_FRACTION

    dofs, ranks = 5772, 8
    scene = tmp_path / "tube_auto.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\nname = "tube_auto"\n'
                     '[solver]\nlinear = "auto"\n')

    def auto_run(name: str, node_MiB: float) -> tuple[dict, list]:
        out = tmp_path / name
        proc = run_fem("run", str(scene), "--out", str(out), "--no-render", "--no-fields", "--quiet", ranks=ranks,
                       cwd=ROOT, env={"SPA_NODE_MEMORY_MIB": f"{node_MiB:.3f}"})
        assert proc.returncode == 0, proc.stderr
        side = json.loads((out / "sidecar.json").read_text())
        assert side["mesh"]["dofs"] == dofs
        return side, json.loads((out / "history.json").read_text())["steps"]

    side, mumps_steps = auto_run("mumps", 1e6)
    assert side["solver"]["linear_choice"].startswith("auto: MUMPS, its analysis-estimated")
    assert side["solver"]["bddc_estimate_MiB"] is None  # not asked for where MUMPS fits
    mumps = side["solver"]["mumps_estimate_MiB"] / AUTO_MEMORY_FRACTION
    probe = run_fem("cases/tube_neohooke.toml", "--mesh-size-mm", "1.6", "--solver", "bddc", "--json",
                    str(tmp_path / "bddc.json"), ranks=ranks, module="fem.linear_probe")
    assert probe.returncode == 0, probe.stderr
    estimate = json.loads((tmp_path / "bddc.json").read_text())["bddc_estimate_MiB_sum"]
    bddc = estimate / AUTO_MEMORY_FRACTION
    assert bddc < mumps  # measured: MUMPS's estimate 356 MiB on these 8 ranks, BDDC's 28 MiB
    side, steps = auto_run("bddc", (mumps + bddc) / 2)  # 80 % of it holds BDDC's estimate, not MUMPS's
    assert side["solver"]["linear_choice"].startswith(f"auto: BDDC on {ranks} subdomains")
    assert "analysis-estimated" in side["solver"]["linear_choice"]
    assert side["solver"]["bddc_estimate_MiB"] == pytest.approx(estimate, abs=0.06)  # the probe rounds to 0.1
    assert side["solver"]["petsc_options"]["pc_type"] == "bddc"
    assert steps[-1]["t"] == pytest.approx(1.0)
    radius = mumps_steps[-1]["inner_radius_mm"]
    assert steps[-1]["inner_radius_mm"] == pytest.approx(radius, rel=1e-6)
    bad = run_fem("run", str(scene), "--out", str(tmp_path / "bad"), "--no-render", "--no-fields", "--quiet",
                  cwd=ROOT, env={"SPA_NODE_MEMORY_MIB": "lots"})
    assert bad.returncode != 0 and not (tmp_path / "bad").exists()
    assert bad.stderr.strip().splitlines()[-1].count("SPA_NODE_MEMORY_MIB='lots'") == 1


@pytest.mark.mpi
@pytest.mark.slow
def test_a_run_on_eight_ranks_repeats_its_partition_and_krylov_counts(tmp_path):
    """The tube with BDDC on 8 ranks, run twice: the same cells on each rank and the same FGMRES
    iterations in every step.  PT-Scotch's threads race (geometry.gmsh_io.create_mesh); with two
    of them, two runs gave cells per rank 111-113 and 111-114 in different orders and FGMRES
    counts 93 / 96 / 110 / 135 / 70 against 85 / 87 / 89 / 109 / 63."""
    scene = tmp_path / "tube_bddc.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\nname = "tube_bddc"\n'
                     '[solver]\nlinear = "bddc"\n')
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        proc = cli("run", str(scene), "--out", str(out), "--no-render", "--no-fields", "--quiet", ranks=8)
        assert proc.returncode == 0, proc.stderr
        side = json.loads((out / "sidecar.json").read_text())
        steps = json.loads((out / "history.json").read_text())["steps"]
        runs.append((side["mesh"]["cells_per_rank"], [s["linear_iterations"] for s in steps]))
    assert len(runs[0][0]) == 8 and sum(runs[0][0]) == side["mesh"]["cells"]
    assert runs[0] == runs[1]


@pytest.mark.mpi
def test_a_rank_killed_by_a_signal_is_named_by_the_launcher(tmp_path):
    """A rank that a signal ends prints no Python error (the kernel's out-of-memory killer sends
    SIGKILL): mpirun's separators were the study's whole message.  ``failure_line`` names the rank
    and the signal instead."""
    import subprocess
    import sys

    from fem.launch import failure_line, fem_env

    kill = tmp_path / "kill_rank1.py"
    kill.write_text("import os, signal\nfrom mpi4py import MPI\n"
                    "if MPI.COMM_WORLD.rank == 1:\n    os.kill(os.getpid(), signal.SIGKILL)\n"
                    "MPI.COMM_WORLD.Barrier()\n")
    proc = subprocess.run(["mpirun", "-n", "2", sys.executable, str(kill)], cwd=ROOT, env=fem_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    line = failure_line(proc.stderr)
    assert line.startswith("error: rank 1 was killed by signal 9 (Killed)"), proc.stderr
    assert "out-of-memory" in line


def test_failure_line_prefers_the_runs_own_error_and_skips_separators():
    from fem.launch import failure_line

    dashes = "-" * 74
    assert failure_line(f"warning: x\nerror: scene.geometry.wf_mm: -1 must be > 0\n{dashes}\n") == \
        "error: scene.geometry.wf_mm: -1 must be > 0"
    assert failure_line(f"{dashes}\nPrimary job terminated normally, but 1 process returned\n{dashes}\n") == \
        "Primary job terminated normally, but 1 process returned"
    assert failure_line("") == "?"
