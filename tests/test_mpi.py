"""Serial and mpirun -n 2 runs of the same scene agree to 1e-6 relative."""

import json

import pytest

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
        crit = [json.loads((tmp_path / f"np{n}" / "sidecar.json").read_text())["stability"]["critical_points"]
                for n in (1, 2)]
        assert len(crit[0]) == len(crit[1]) == 1 and crit[0][0]["t"] == pytest.approx(crit[1][0]["t"], rel=1e-6)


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
    steps, radii and tangent eigenvalues to 1e-6, and the same critical pressure."""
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
