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
    its base and then the overlay (here buckling.toml: the half model's antisymmetric modes
    followed, the ramp stopped at their zero)."""
    from fem.scene import load_scene
    from studies.sweep import load_spec, write_scenes

    files = write_scenes(load_spec(ROOT / "studies" / "specs" / "buckling.toml"), tmp_path / "out")
    assert len(files) == 6 and {d for _, _, d in files} == {"as_is"}
    scene = load_scene(files[("8-14-16_dragon_skin_20", "block", "as_is")])
    assert scene.geometry.get("half", True) is not False and scene.geometry["wf_mm"] == 14.0
    assert scene.solver.stability_antisymmetric_bc == "symmetry" and scene.solver.stability_eigenvalues == 2
    assert [s.qoi for s in scene.stop] == ["block_force_N", "tangent_eigenvalue_min_antisym_MPa_mm2"]


def test_report_at_a_falling_quantity():
    """value_at finds where a quantity first reaches its level from the side it starts on: a
    tip angle rising to 90 deg, a tangent eigenvalue falling to 0 (a bifurcation's pressure)."""
    from studies.sweep import value_at

    steps = [{"p": 10.0, "w": 3.0, "a": 30.0}, {"p": 20.0, "w": 1.0, "a": 80.0}, {"p": 30.0, "w": -1.0, "a": 100.0},
             {"p": 40.0, "w": 2.0, "a": 120.0}]
    assert value_at(steps, "w", 0.0, "p") == pytest.approx(25.0)
    assert value_at(steps, "a", 90.0, "p") == pytest.approx(25.0)
    assert value_at(steps, "a", 30.0, "p") is None and value_at(steps, "a", 200.0, "p") is None


def test_buckling_summary_reads_the_sweep_and_the_run_folders(tmp_path):
    """studies.buckling: the half model's buckling pressure is the sweep's report at the
    antisymmetric eigenvalue's zero, its critical points come from the run's sidecar (kept in
    <folder>.incomplete for a run that ended short), a configuration without a crossing has None,
    and a seeded full-model run is read by the span criterion."""
    from studies.buckling import summarize

    side = {"stability": {"critical_points": [{"t": 0.5, "kind": "limit"}],
                          "antisymmetric": {"critical_points": [{"t": 0.4, "kind": "bifurcation"}]}}}
    (tmp_path / "runs" / "a.incomplete").mkdir(parents=True)
    (tmp_path / "runs" / "a.incomplete" / "sidecar.json").write_text(json.dumps(side))
    run = {"status": "incomplete", "message": "no convergence", "wall_s": 1.0, "dofs": 10, "newton_iterations": 3}
    sweep = {"designs": [
        {"base": "A", "p_bifurcation_kPa": 42.4, "F_bifurcation_N": 0.69, "angle_bifurcation_deg": 24.0,
         "F_max_N": 0.7, "p_end_kPa": 45.0, "runs": {"block": {**run, "scene": "scenes/a.toml"}}},
        {"base": "B", "p_bifurcation_kPa": None, "F_bifurcation_N": None, "angle_bifurcation_deg": None,
         "F_max_N": 5.6, "p_end_kPa": 257.0,
         "runs": {"block": {**run, "status": "completed", "scene": "scenes/b.toml"}}},
        {"base": "C", "p_bifurcation_kPa": None, "F_bifurcation_N": None, "angle_bifurcation_deg": None,
         "F_max_N": 1.0, "p_end_kPa": 9.0,
         "runs": {"block": {**run, "scene": "scenes/c.toml", "folder": str(tmp_path / "runs" / "c.incomplete")}}}]}
    # C: its run ended short beside a complete result of an earlier scene; the record names its folder
    for name, t in (("c", 0.9), ("c.incomplete", 0.2)):
        (tmp_path / "runs" / name).mkdir(parents=True)
        (tmp_path / "runs" / name / "sidecar.json").write_text(json.dumps(
            {"stability": {"critical_points": [{"t": t, "kind": "limit"}]}}))
    a, b, c = summarize(sweep, tmp_path)
    assert c["symmetric_critical_points"] == [{"t": 0.2, "kind": "limit"}]
    assert c["folder"] == str(tmp_path / "runs" / "c.incomplete")
    assert a["buckling_pressure_kPa"] == 42.4 and a["symmetric_critical_points"] == [{"t": 0.5, "kind": "limit"}]
    assert a["antisymmetric_critical_points"] == [{"t": 0.4, "kind": "bifurcation"}]
    assert b["buckling_pressure_kPa"] is None and b["antisymmetric_critical_points"] == []
    # --full: the case on the full model, seeded with the half run's mode mirrored through z = 0
    from fem.scene import load_scene
    from studies.buckling import SEED_MM, full_row, seeded_scene

    case = ROOT / "cases" / "bending" / "8-10-16_ecoflex_0030_block.toml"
    scene = load_scene(seeded_scene(case, tmp_path / "runs" / "a.incomplete" / "m.npz", tmp_path / "full", "A"))
    assert scene.geometry["half"] is False and scene.imperfection.mirror == "z"
    assert scene.imperfection.amplitude_mm == SEED_MM and scene.imperfection.parity == "antisymmetric"
    assert (tmp_path / "full" / scene.imperfection.mode).resolve() == (tmp_path / "runs" / "a.incomplete" / "m.npz")
    h = [{"pressure_kPa": p, "span_z_mm": w, "block_force_N": f, "tip_lateral_mm": z}
         for p, w, f, z in ((40.0, 16.0, 0.6, 0.0), (44.0, 20.0, 0.7, 2.0), (46.0, 28.0, 0.72, 6.0))]
    fr = full_row({"scene": "scenes/a.toml", "history": h, "status": "incomplete"}, tmp_path)
    assert fr["buckling_pressure_kPa"] == pytest.approx(45.0) and fr["block_force_at_buckling_N"] == pytest.approx(0.71)
    assert fr["end_pressure_kPa"] == 46.0 and fr["picture"].endswith("a.incomplete/deformed.png")


def test_design_answers_apply_the_buckling_constraint(tmp_path):
    """studies.design: a design's stability limit under block force is the first zero of either
    tangent eigenvalue (antisymmetric: lateral buckling; symmetric: limit point) or the ramp's end;
    the best force per mL is the best among the designs stable to 1.2 x p180, and a lateral
    check's scene is the design's block scene with the antisymmetric modes, ramped to 1.25 x p180."""
    from fem.scene import load_scene
    from studies.design import answers, lateral_scene, stability_limit

    def rec(w_anti, w_sym, status="stopped"):
        h = [{"pressure_kPa": p, "tangent_eigenvalue_min_antisym_MPa_mm2": a, "tangent_eigenvalue_min_MPa_mm2": s}
             for p, a, s in zip((10.0, 20.0, 30.0, 40.0), w_anti, w_sym)]
        return {"history": h, "status": status, "wall_s": 1.0}

    buckles = stability_limit(rec((3, 1, -1, -2), (5, 4, 3, 2)), 20.0)  # lateral zero at 25 kPa
    assert buckles["lateral_buckling_kPa"] == pytest.approx(25.0) and buckles["limit_point_kPa"] is None
    assert buckles["limited_by"] == "lateral buckling" and buckles["qualifies"]  # 25 >= 1.2 x 20
    snaps = stability_limit(rec((3, 2, 1.5, 1), (2, 1, -1, -2)), 22.0)  # limit point at 25 kPa < 26.4
    assert snaps["limited_by"] == "limit point" and not snaps["qualifies"]
    holds = stability_limit(rec((3, 2, 2, 2), (3, 3, 3, 3), "completed"), 30.0)  # stable to the end, 40
    assert holds["stable_to_kPa"] == 40.0 and holds["qualifies"]
    rows = [{"base": "s", "design": d, "wc_mm": 8.0, "wf_mm": wf, "force_per_air_N_per_mL": npm, "F180_N": 1.0,
             "air180_mL": 1.0 / npm, "p180_kPa": 20.0, "lateral": lat}
            for d, wf, npm, lat in (("a", 10.0, 0.2, snaps), ("b", 12.0, 0.1, buckles), ("c", 14.0, 0.05, None))]
    ans = answers(rows)["s"]
    assert ans["best_force_per_air"]["design"] == "b" and ans["best_force_per_air_unconstrained"]["design"] == "a"
    assert ans["rejected_by_buckling"] == ["a"]
    scene = load_scene(lateral_scene(ROOT / "cases" / "bending" / "8-10-16_ecoflex_0030_block.toml", 40.0,
                                     tmp_path / "lateral"))
    assert scene.solver.stability_antisymmetric_bc == "symmetry" and scene.geometry["wf_mm"] == 10.0
    assert scene.pressures[0].points[-1] == (1.0, pytest.approx(50.0))


@pytest.mark.slow
def test_make_design_pipeline_on_two_designs(tmp_path):
    """``make design`` end to end on a two-point spec at a coarse mesh (fiber_wall.toml's reports,
    one silicone, wf = 10 and 12 mm): the sweep, the design numbers, the lateral-buckling checks
    and the files (summary.json / .md, front.png, analytic_vs_fem.png).  The larger fiber wall
    bends at the lower pressure, takes more air and gives more block force at its p180, as in the
    full sweep; each checked design has a stability limit above zero."""
    from studies.design import main

    full = (ROOT / "studies" / "specs" / "fiber_wall.toml").read_text()
    cases = ROOT / "cases" / "bending"
    spec = (f'[study]\nname = "design_two"\nfidelity = "coarse"\n\n[[base]]\nlabel = "dragon_skin_10"\n'
            f'scenes = {{ free = "{cases / "8-10-16_dragon_skin_10_free.toml"}", '
            f'block = "{cases / "8-10-16_dragon_skin_10_block.toml"}" }}\nparams = {{ p_ref_kPa = 75.0 }}\n\n'
            '[[sweep]]\nwc_mm = [8.0]\nwf_mm = [10.0, 12.0]\n\n' + full[full.index("[add.free]"):]
            + SPEC[SPEC.index("[fidelity.coarse]"):])
    (tmp_path / "spec.toml").write_text(spec)
    assert main(["--spec", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "out"), "--workers", "2"]) == 0
    out = tmp_path / "out"
    for name in ("summary.json", "summary.md", "front.png", "analytic_vs_fem.png"):
        assert (out / name).stat().st_size > 0, name
    s = json.loads((out / "summary.json").read_text())
    small, large = sorted(s["designs"], key=lambda r: r["wf_mm"])
    assert large["p180_kPa"] < small["p180_kPa"] and large["air180_mL"] > small["air180_mL"]
    assert large["F180_N"] > small["F180_N"] > 0 and small["sun_p180_kPa"] > 0
    checked = [r for r in s["designs"] if r.get("lateral")]
    assert checked and all(r["lateral"]["stable_to_kPa"] > 0 for r in checked)
    assert s["answers"]["dragon_skin_10"]["pareto_front"]


def _finished_run(tmp_path: Path, **sidecar) -> tuple[Path, Path, Path]:
    """(parent, child, out): a child scene extending a copy of the neo-Hookean tube, and a
    finished run of it in ``out`` whose sidecar records its resolved data (and ``sidecar``)."""
    from scenes import load_scene_data

    parent = tmp_path / "parent.toml"
    parent.write_text((ROOT / "cases" / "tube_neohooke.toml").read_text())
    child = tmp_path / "child.toml"
    child.write_text(f'[scene]\nextends = "{parent}"\nname = "child"\n')
    out = tmp_path / "run"
    out.mkdir()
    side = {"scene_toml": child.read_text(), "scene_data": json.loads(json.dumps(load_scene_data(child)[0])),
            "status": "completed", "message": "completed", "wall_s": {"total_s": 1.0, "solve_s": 1.0},
            "mesh": {"dofs": 10}, "newton_iterations_total": 3, "steps": 1, "ranks": 1, **sidecar}
    (out / "sidecar.json").write_text(json.dumps(side))
    (out / "history.json").write_text(json.dumps({"steps": []}))
    return parent, child, out


def test_a_finished_run_resumes_only_for_the_same_resolved_scene(tmp_path):
    """A run is found again by its scene's resolved data: a comment added to the scene finds it,
    editing the scene it extends (the text of the child unchanged) must run it again, not hand
    back the old result."""
    from studies.runner import load_record

    parent, child, out = _finished_run(tmp_path)
    assert load_record(child, out)["resumed"]
    assert load_record(child, out, "fast")["resumed"]  # a sidecar without its fidelity: all of the data counts
    child.write_text("# a comment on the child\n" + child.read_text())
    assert load_record(child, out)["resumed"]
    parent.write_text(parent.read_text().replace("outer_radius_mm = 20.0", "outer_radius_mm = 21.0"))
    assert load_record(child, out) is None


def test_a_finished_run_resumes_when_another_preset_changes_but_not_its_own(tmp_path):
    """Of the fidelities only the run's own counts: a changed accurate preset (or default) finds
    the fast run again; a changed fast preset, or asking for accurate, runs again."""
    from studies.runner import load_record

    parent, child, out = _finished_run(tmp_path, fidelity={"name": "fast"})
    text = parent.read_text()
    assert load_record(child, out, "fast")["resumed"]
    assert load_record(child, out, "accurate") is None
    parent.write_text(text.replace("mesh_size_mm = 0.8", "mesh_size_mm = 0.7"))  # the accurate preset
    assert load_record(child, out, "fast")["resumed"] and load_record(child, out)["resumed"]
    parent.write_text(text.replace('fidelity = "fast"', 'fidelity = "accurate"', 1))  # the default
    assert load_record(child, out, "fast")["resumed"] and load_record(child, out) is None
    parent.write_text(text.replace("mesh_size_mm = 1.6", "mesh_size_mm = 1.5"))  # the run's own preset
    assert load_record(child, out, "fast") is None
