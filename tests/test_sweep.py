"""studies.sweep: a study spec over scenes.  A two-point sweep at a coarse fidelity, and bad
specs refused with one line naming the field before anything runs."""

import json
from pathlib import Path

import pytest

from conftest import ROOT

FREE = ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_free.toml"
SPEC = f'''
[study]
name = "two_point"
fidelity = "coarse"

[[base]]
label = "dragon_skin_10"
scenes = {{ free = "{FREE}" }}

[[sweep]]
wf_mm = [10.0, 12.0]

[[report]]
name = "p90_kPa"
run = "free"
quantity = "pressure_kPa"
at = {{ qoi = "tip_angle_deg", value = 90.0 }}

[[report]]
name = "V90_mm3"
run = "free"
quantity = "cavity_volume_mm3"
at = {{ qoi = "tip_angle_deg", value = 90.0 }}

[add.free]
qoi = [{{ name = "strain_max", kind = "max_principal_strain", regions = ["inner", "outer", "scl"] }}]

[fidelity.coarse]
mesh_size_mm = 8.0
degree = 2
quadrature_degree = 2
geometry_order = 1
dt_initial = 0.02
dt_max = 0.1
'''


@pytest.mark.slow
def test_two_point_sweep_at_coarse_fidelity(tmp_path, monkeypatch):
    """wf = 10 and 12 mm around the 8 mm channel, Dragon Skin 10, to 90 deg at an 8 mm mesh: the
    larger fiber wall bends at a lower pressure (as 8-14-16 does against 8-10-16, in the
    experiment and in the fast runs) with a larger cavity, and the summary holds both designs,
    their runs and their reports."""
    from studies.sweep import load_spec, run_sweep

    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SPEC.replace("[[report]]", "[[report]]", 1)
                         + '\n[[report]]\nname = "strain90"\nrun = "free"\nquantity = "strain_max"\n'
                           'at = { qoi = "tip_angle_deg", value = 90.0 }\n')
    text = spec_path.read_text()
    # stop at 95 deg: the test needs the 90 deg state only
    base = tmp_path / "stop95.toml"
    base.write_text(f'[scene]\nextends = "{FREE}"\nname = "stop95"\n[[stop]]\nqoi = "tip_angle_deg"\nabove = 95.0\n')
    spec_path.write_text(text.replace(str(FREE), str(base)))
    spec = load_spec(spec_path)
    summary, _ = run_sweep(spec, tmp_path / "out", workers=2)
    saved = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert saved["runs"] == 2 and len(saved["designs"]) == 2
    small, large = sorted(saved["designs"], key=lambda d: d["wf_mm"])
    for d in (small, large):
        assert d["runs"]["free"]["status"] == "stopped", d["runs"]["free"]["message"]
        assert d["p90_kPa"] > 0 and d["V90_mm3"] > 0 and 0 < d["strain90"] < 2
    assert large["p90_kPa"] < small["p90_kPa"]
    assert large["V90_mm3"] > small["V90_mm3"]
    assert summary["wall_s_total"] > 0
    # the same spec named by a relative path finds both finished runs: nothing runs again
    monkeypatch.chdir(tmp_path)
    _, again = run_sweep(load_spec(Path("spec.toml")), Path("out"), workers=2)
    assert all(r.get("resumed") for r in again.values()), [r.get("status") for r in again.values()]


BAD = {
    "unknown_section": ("\n[plots]\nx = 1\n", "spec.plots: unknown section"),
    "bad_range": ("", "spec.sweep[0].wf_mm.steps"),
    "bad_run": ("", "spec.report[0].run: 'bent'"),
    "geometry_refuses": ("", "spec design wf8p5 of base dragon_skin_10 (free): scene.geometry.fiber_layer_mm = 0.5 "
                             "does not fit between the channel and the fiber wall"),
    "unknown_param": ("", "spec.report[0].at.value: 'p_op_kPa'"),
    "unsweepable_key": ("", "spec.sweep[0].solver.rtol: a sweep key is a geometry key or materials.<region>.<key>"),
    "material_refuses": ("", "spec design inner_kappa_over_mum5 of base dragon_skin_10 (free): scene.materials.inner:"),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_spec_is_one_line(case, tmp_path, capsys):
    from studies.sweep import main

    text = SPEC + BAD[case][0]
    if case == "bad_range":
        text = text.replace("wf_mm = [10.0, 12.0]", "wf_mm = { from = 10.0, to = 12.0, steps = 1 }")
    if case == "bad_run":
        text = text.replace('run = "free"', 'run = "bent"', 1)
    if case == "geometry_refuses":
        text = text.replace("wf_mm = [10.0, 12.0]", "wf_mm = [10.0, 8.5]")
    if case == "unknown_param":
        text = text.replace("value = 90.0 }", 'value = "p_op_kPa" }', 1)
    if case == "unsweepable_key":
        text = text.replace("wf_mm = [10.0, 12.0]", '"solver.rtol" = [1e-6, 1e-8]')
    if case == "material_refuses":
        text = text.replace("wf_mm = [10.0, 12.0]", '"materials.inner.kappa_over_mu" = [100.0, -5.0]')
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    assert main([str(spec), "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and BAD[case][1] in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_material_keys_are_swept_in_every_region(tmp_path):
    """"materials.*.kappa_over_mu" writes the value into every region of the base scene and
    "materials.<region>.<key>" into that region only; the generated scenes load with them."""
    from fem.scene import load_scene
    from studies.sweep import load_spec, write_scenes

    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SPEC.replace("wf_mm = [10.0, 12.0]", '"materials.*.kappa_over_mu" = [1000.0]\n'
                                      'materials.scl.stress_scale = [1.0, 2.0]'))
    files = write_scenes(load_spec(spec_path), tmp_path / "out")
    assert sorted(d for _, _, d in files) == ["all_kappa_over_mu1000_scl_stress_scale1",
                                              "all_kappa_over_mu1000_scl_stress_scale2"]
    scene = load_scene(files[("dragon_skin_10", "free", "all_kappa_over_mu1000_scl_stress_scale2")])
    assert {m.kappa_over_mu for m in scene.materials.values()} == {1000.0} and len(scene.materials) == 5
    assert scene.materials["scl"].stress_scale == 2.0 and scene.materials["inner"].stress_scale == 1.0
    assert scene.materials["inner"].preset  # the base's table is merged into, not replaced


def test_overlay_without_sweep_runs_the_bases_as_they_are(tmp_path):
    """No [[sweep]]: one design, "as_is", per base; [study] overlay: each generated scene extends
    its base and then the overlay (here the full model of a half-model block-force case)."""
    from fem.scene import load_scene
    from studies.sweep import load_spec, write_scenes

    files = write_scenes(load_spec(ROOT / "studies" / "specs" / "buckling.toml"), tmp_path / "out")
    assert len(files) == 6 and {d for _, _, d in files} == {"as_is"}
    scene = load_scene(files[("8-14-16_dragon_skin_20", "block", "as_is")])
    assert scene.geometry["half"] is False and scene.geometry["wf_mm"] == 14.0
    assert {b.name for b in scene.bcs} == {"clamp", "plate"} and scene.solver.stability_eigenvalues == 2
    assert "span_z_mm" in {q.name for q in scene.qois}


def test_buckling_summary_reads_the_sweep_and_the_run_folders(tmp_path):
    """studies.buckling.summarize: the buckling pressure is the sweep's span report, the run's
    critical points come from its sidecar (kept in <folder>.incomplete for a run that ended
    short), and a configuration that never reaches the span has None."""
    from studies.buckling import summarize

    side = {"stability": {"critical_points": [{"t": 0.5, "kind": "limit"}]}}
    (tmp_path / "runs" / "a.incomplete").mkdir(parents=True)
    (tmp_path / "runs" / "a.incomplete" / "sidecar.json").write_text(json.dumps(side))
    run = {"status": "incomplete", "message": "no convergence", "wall_s": 1.0, "dofs": 10, "newton_iterations": 3}
    sweep = {"designs": [
        {"base": "A", "p_buckle_kPa": 42.8, "F_buckle_N": 0.69, "F_max_N": 0.7, "p_end_kPa": 42.9,
         "lateral_end_mm": 4.9, "runs": {"block": {**run, "scene": "scenes/a.toml"}}},
        {"base": "B", "p_buckle_kPa": None, "F_buckle_N": None, "F_max_N": 5.6, "p_end_kPa": 257.0,
         "lateral_end_mm": 0.0, "runs": {"block": {**run, "status": "completed", "scene": "scenes/b.toml"}}}]}
    a, b = summarize(sweep, tmp_path)
    assert a["buckling_pressure_kPa"] == 42.8 and a["critical_points"] == [{"t": 0.5, "kind": "limit"}]
    assert a["picture"].endswith("a.incomplete/deformed.png")
    assert b["buckling_pressure_kPa"] is None and b["critical_points"] == [] and b["picture"] is None
