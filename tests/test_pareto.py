"""The speed-accuracy study (studies/pareto.py, pareto_families.py, pareto_qois.py, richardson.py)
and the nested refinement it rests on (``fidelity.refine``): Richardson extrapolation against a
known expansion, the history interpolants against polynomials, the refined grid against hand
counts, and the study's pipeline on a small scene."""

import dataclasses
import json

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from geometry import GeometryError, create_mesh
from scenes.schema import MESH_KEYS
from studies import pareto, pareto_families, pareto_qois, richardson

from conftest import ROOT


@pytest.mark.parametrize("p", [1.0, 2.0, 3.5])
def test_richardson_recovers_order_and_limit_of_an_exact_expansion(p):
    """f(h) = f_inf + C h^p on h = 1, 1/2, 1/3: the order and the limit come back exactly."""
    f = tuple(7.0 - 0.8 * (1.0 / r) ** p for r in richardson.LEVELS)
    res = richardson.richardson(f)
    assert res["observed_order"] == pytest.approx(p, rel=1e-8)
    assert res["extrapolated"] == pytest.approx(7.0, rel=1e-10)
    assert res["error_estimate"] == pytest.approx(1.25 * abs(7.0 - f[2]), rel=1e-6)


def test_richardson_with_a_higher_order_term_estimates_the_error_it_makes():
    """With a second term the estimate is not exact, but the GCI bounds the finest level's
    true error (the reason for the safety factor)."""
    f = tuple(3.0 + 0.5 / r ** 2 + 0.2 / r ** 3 for r in richardson.LEVELS)
    res = richardson.richardson(f)
    assert 2.0 < res["observed_order"] < 3.0
    assert abs(f[2] - 3.0) <= res["error_estimate"] + abs(res["extrapolated"] - 3.0)
    assert abs(res["extrapolated"] - 3.0) < 0.2 * abs(f[2] - 3.0)


def test_richardson_refuses_an_order_where_differences_grow_or_change_sign():
    assert richardson.observed_order((1.0, 1.1, 1.05)) is None  # oscillating
    assert richardson.observed_order((1.0, 1.1, 1.3)) is None  # growing
    res = richardson.richardson((1.0, 1.1, 1.05))
    assert res["observed_order"] is None and res["error_estimate"] == pytest.approx(0.05)


def test_history_interpolants_are_exact_on_quadratics():
    """The key quantities come from the load steps by a local quadratic: exact on a quadratic
    history whatever the step sizes (linear interpolation is not)."""
    p = np.array([0.0, 3.0, 7.5, 20.0, 41.0, 70.0, 95.0, 130.0])
    y = 0.01 * p ** 2 + 0.3 * p
    for x0 in (5.0, 40.0, 100.0, 129.0):
        assert pareto_qois.quadratic_at(p, y, x0) == pytest.approx(0.01 * x0 ** 2 + 0.3 * x0, rel=1e-12)
    level = 0.01 * 111.0 ** 2 + 0.3 * 111.0
    assert pareto_qois.crossing(p, y, level) == pytest.approx(111.0, rel=1e-12)
    assert abs(np.interp(level, y, p) - 111.0) > 0.5  # what linear interpolation would give
    assert pareto_qois.quadratic_at(p, y, 131.0) is None and pareto_qois.crossing(p, y, 1e6) is None
    # a last step that landed on the target up to rounding (119.99999999999999 mmHg) reaches it
    q = np.array([0.0, 48.26, 96.52, 119.99999999999999])
    assert pareto_qois.quadratic_at(q, q ** 2, 120.0) == pytest.approx(14400.0, rel=1e-12)


def test_targets_are_met_missed_or_not_measured():
    """A bound is met at or below its goal; a point that did not run, or has no error (no
    reference), is not measured, not met."""
    fam = dataclasses.replace(pareto.FAMILIES["bending_free"], targets=(
        pareto_families.Target("fast", max_error_rel=0.03, max_wall_s=20.0, max_vs_baseline=1 / 3),
        pareto_families.Target("accurate", max_error_rel=0.005)))
    rows = pareto.check_targets(fam, [{"label": "fast", "error_rel": 0.03, "wall_s": 45.1, "wall_vs_baseline": None}])
    assert [(r["point"], r["what"], r["met"]) for r in rows] == [
        ("fast", "error", True), ("fast", "wall s", False), ("fast", "x baseline", None), ("accurate", "error", None)]
    free = pareto.FAMILIES["bending_free"].targets
    assert [(t.point, t.max_error_rel, t.max_wall_s) for t in free] == [("fast", 0.03, 20.0),
                                                                        ("accurate", 0.005, 120.0)]


def test_front_keeps_only_points_nothing_beats():
    pts = [{"label": "a", "wall_s": 10, "error_rel": 0.1}, {"label": "b", "wall_s": 20, "error_rel": 0.01},
           {"label": "c", "wall_s": 30, "error_rel": 0.05}, {"label": "d", "wall_s": 5, "error_rel": None}]
    assert pareto.front(pts) == ["a", "b"]


def test_front_takes_the_same_state_to_newton_tolerance_as_a_tie():
    """Two points that end on one discrete state (the periodic chamber's fast and h8_q2_big:
    errors 2.40912468559e-2 and 2.40912468493e-2) tie: the slower is off the front.  A real
    difference of 1e-4 relative still counts."""
    same = [{"label": "fast", "wall_s": 10.2, "error_rel": 0.024091246855944992},
            {"label": "big", "wall_s": 24.5, "error_rel": 0.024091246849267667}]
    assert pareto.front(same) == ["fast"]
    apart = [same[0], {"label": "big", "wall_s": 24.5, "error_rel": 0.024091246855944992 * (1 - 1e-4)}]
    assert pareto.front(apart) == ["fast", "big"]


def test_refine_divides_every_grid_interval_including_the_thin_layers():
    """refine = 2 on the actuator's grid: 8x the tetrahedra, the same volumes, and the 0.5 mm
    fiber layer two elements thick (its cells are half as tall: 2x the cells per section)."""
    dims = {"length_mm": 20.0, "cap_mm": 4.0, "fiber_layer_mm": 0.5, "half": True}
    counts, fiber = [], []
    for r in (1, 2):
        mesh, ct, ft, tags = create_mesh("actuator", dims, 4.0, 1, refine=r)
        dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
        counts.append(MPI.COMM_WORLD.allreduce(mesh.topology.index_map(3).size_local))
        fiber.append(MPI.COMM_WORLD.allreduce(int((ct.values == tags.cells["fiber"]).sum())))
        vol = MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(1.0 * dx(tags.cells["fiber"]))))
        assert vol == pytest.approx(0.5 * (10.0 ** 2 - 9.0 ** 2) * 20.0, rel=1e-10)
    assert counts[1] == 8 * counts[0]
    assert fiber[1] == 8 * fiber[0]


def test_refine_on_an_unstructured_builder_is_refused_by_name():
    with pytest.raises(GeometryError, match="fidelity.refine = 2"):
        create_mesh("tube", {"inner_radius_mm": 2.0, "outer_radius_mm": 4.0, "height_mm": 4.0}, 2.0, 1, refine=2)


def test_refine_out_of_range_is_one_line_naming_the_field(tmp_path):
    from scenes import SceneError, load_scene

    scene = tmp_path / "s.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\n'
                     '[fidelity.fast]\nmesh_size_mm = 2.0\nrefine = 0\n')
    with pytest.raises(SceneError, match=r"fidelity\.fast\.refine.*0 must be an integer in 1\.\.8"):
        load_scene(scene)


def test_overlay_is_a_loadable_scene_with_the_point_fidelity(tmp_path):
    from scenes import load_scene

    # its refine 3 is an extra level (run by --levels 1 2 3), here with the others
    fam = dataclasses.replace(pareto.FAMILIES["cuff_chamber"], levels=(1, 2, 3))
    jobs = pareto.jobs("cuff_chamber", fam, tmp_path)
    labels = [j[0] for j in jobs]
    assert labels[:3] == ["reference_r1", "reference_r2", "reference_r3"] and "baseline" in labels
    scene = load_scene(jobs[2][1])
    fid = scene.fidelity("point")
    assert fid.refine == 3 and fid.quadrature_degree == 4 and scene.solver.rtol == 1e-9
    assert [s.qoi for s in scene.stop] == ["pressure_mmHg"]
    # the baseline is the fast preset before the front was measured, shipped now as fine (4 mm);
    # the presets fast and accurate are points of the ladder by name
    base = load_scene(next(j for j in jobs if j[0] == "baseline")[1])
    assert base.fidelity("point") == load_scene(fam.case).fidelity("fine")
    assert {"fast", "accurate"} <= set(labels)


@pytest.mark.slow
def test_pipeline_writes_family_json_figure_and_summary(tmp_path, monkeypatch):
    """A family of cheap points through the whole pipeline: one 16 x 30 mm cuff chamber, P1 at
    16 mm (a few thousand DOFs at refine = 3), three reference levels and two ladder points.
    The JSON has the reference's order and extrapolation, every point's error, the front, and
    the figure exists.  The third level is an ``extra_levels`` one, run by ``--levels 1 2 3``
    (with the reference levels checkpointing): a later invocation without ``--levels`` reads it
    instead of dropping it, and runs nothing again."""
    small = '[geometry]\nchamber_width_mm = 16.0\nchamber_height_mm = 30.0\n\n'
    p1 = {"mesh_size_mm": 16.0, "degree": 1, "quadrature_degree": 2, "geometry_order": 1,
          "dt_initial": 0.25, "dt_min": 1e-3, "dt_max": 0.25}
    fam = pareto_families.Family(
        case="cases/cuff/base_cycle.toml", key="inflation_mm_at_120mmHg", qois=pareto_qois.cuff_qois, grid=p1,
        overlay=small + pareto.FAMILIES["cuff_chamber"].overlay,
        ladder=(pareto_families.Point("loose", {**p1, "newton_rtol": 1e-5}),
                pareto_families.Point("baseline", {**p1, "dt_initial": 0.1, "dt_max": 0.1})),
        reference_solver={"rtol": 1e-9}, levels=(1, 2), extra_levels=(3,),
        targets=(pareto_families.Target("loose", max_error_rel=1.0, max_median_newton=0.5),))
    monkeypatch.setattr(pareto, "FAMILIES", {"tiny": fam})
    assert pareto.main(["--out", str(tmp_path), "--np", "1", "--levels", "1", "2", "3"]) == 0
    res = json.loads((tmp_path / "tiny.json").read_text())
    ref = res["reference"]
    assert len(ref["values"]) == 3 and ref["dofs"][0] < ref["dofs"][1] < ref["dofs"][2]
    assert all(0.05 < v < 20.0 for v in ref["values"])  # mm of inflation at 120 mmHg
    assert isinstance(ref["extrapolated"], float) and ref["error_estimate"] >= 0
    pts = {p["label"]: p for p in res["points"]}
    errors = [pts[f"reference_r{r}"]["error_rel"] for r in (1, 2, 3)]
    assert errors[0] > errors[1] > errors[2]  # refinement converges toward the extrapolated value
    # the looser Newton tolerance on the level-1 grid moves the answer far less than the mesh does
    loose, r1 = pts["loose"]["inflation_mm_at_120mmHg"], pts["reference_r1"]["inflation_mm_at_120mmHg"]
    assert loose == pytest.approx(r1, rel=1e-5) and pts["loose"]["wall_vs_baseline"] > 0
    assert pts["loose"]["fidelity"]["refine"] == 1 and pts["reference_r3"]["fidelity"]["refine"] == 3
    assert res["front"] and (tmp_path / "tiny.png").stat().st_size > 1000
    summary = (tmp_path / "summary.md").read_text()
    # P1 this coarse is pre-asymptotic (differences 0.098, 0.070 mm: no order), and the summary says so
    assert "tiny" in summary and "Reference (refine 1, 2, 3:" in summary
    assert ("GCI, safety factor 1.25" if ref["observed_order"] else "the change between the last two levels") in summary
    # the targets: an error bound of 100 % is met, a median of half a Newton iteration per step is not
    assert [(t["what"], t["met"]) for t in res["targets"]] == [("error", True), ("median Newton per step", False)]
    assert res["targets"][0]["measured"] == pts["loose"]["error_rel"]
    assert "| loose | error |" in summary and "| loose | median Newton per step |" in summary and "missed" in summary
    assert not list(tmp_path.glob("runs/tiny/*.checkpoint"))  # finished runs leave no checkpoint
    assert res["levels_under_way"] == []
    ran = []
    monkeypatch.setattr("studies.runner.run_case", lambda *a, **k: ran.append(a) or {})
    assert pareto.main(["--out", str(tmp_path), "--np", "1"]) == 0
    res2 = json.loads((tmp_path / "tiny.json").read_text())
    again = res2["reference"]
    assert not ran and again["levels"] == [1, 2, 3] and again["values"] == ref["values"]
    # a point read back reports the wall time its process took when it ran (start-up included), not
    # the sidecar's shorter in-run total: a ratio against a freshly run baseline stays fair
    assert {p["label"]: p["wall_s"] for p in res2["points"]} == {p["label"]: p["wall_s"] for p in res["points"]}


def test_the_shipped_bending_presets_are_the_measured_ladder_points(tmp_path):
    """docs/fidelity.md and the scene files state the errors of ser_h6_q4 and ser_h4_q4 as the
    errors of the DS10 8-10-16 fast and accurate presets (serendipity bricks), and those of
    graded_h4_q2_axial12 and graded_h4_q2 as the errors of its tetrahedral fast_tet and
    accurate_tet: they must mesh the same dimensions with the same fidelity and solver.  The
    baseline and h4_q2 keep the ungraded
    fast grid of before, against which the graded presets are measured.  The reference levels and
    the order study mesh the graded grid (1 mm zones in two elements along the axis at refine 1);
    the first order study, now a cross-check, keeps the ungraded grid it was measured on."""
    from fem.scene import load_scene

    fam = pareto.FAMILIES["bending_free"]
    scenes = {label: load_scene(path) for label, path, _, _ in pareto.jobs("bending_free", fam, tmp_path)}
    case = load_scene(fam.case)
    presets = {"fast": "ser_h6_q4", "accurate": "ser_h4_q4", "fast_tet": "graded_h4_q2_axial12",
               "accurate_tet": "graded_h4_q2"}
    for preset, point in presets.items():
        assert case.fidelity(preset) == scenes[point].fidelity("point"), preset
        assert case.mesh_geometry(case.fidelity(preset)) == scenes[point].mesh_geometry(scenes[point].fidelity("point"))
        assert case.solver == scenes[point].solver, preset
    # the zones' 1 mm in two elements of 0.5 mm, and along the middle 12 / 8 / 12 / 8 mm
    for preset, along in (("fast", 12.0), ("accurate", 8.0), ("fast_tet", 12.0), ("accurate_tet", 8.0)):
        fid = case.fidelity(preset)
        graded = case.mesh_geometry(fid)
        assert graded["root_zone_mm"] == graded["tip_zone_mm"] == 1.0, preset
        assert graded["zone_size_factor"] * fid.mesh_size_mm == pytest.approx(1.0, rel=1e-12), preset
        assert graded["axial_size_factor"] * fid.mesh_size_mm == pytest.approx(along, rel=1e-12), preset
    assert [case.fidelity(p).element for p in presets] == ["serendipity", "serendipity", "lagrange", "lagrange"]
    for label in ("baseline", "h4_q2", "cross_bending_short_segment_r1", "cross_bending_short_segment_hex_r3"):
        dims = scenes[label].mesh_geometry(scenes[label].fidelity("point"))
        assert dims.get("root_zone_mm", 0.0) == 0.0 == dims.get("tip_zone_mm", 0.0), label
    for label in ("reference_r1", "reference_r2", "order_r1", "order_r2", "order_r3"):
        fid = scenes[label].fidelity("point")
        dims = scenes[label].mesh_geometry(fid)
        assert dims["root_zone_mm"] == dims["tip_zone_mm"] == 1.0, label
        assert dims["zone_size_factor"] * fid.mesh_size_mm == pytest.approx(1.0, rel=1e-12), label
        assert (fid.mesh_size_mm, dims["axial_size_factor"]) == (6.0, 2.0), label
        assert (fid.refine, dims["length_mm"]) == ((int(label[-1]), 60.0 if label.startswith("ref") else 10.0)), label
    fast12 = scenes["graded_h4_q2_axial12"]
    assert fast12.mesh_geometry(fast12.fidelity("point"))["axial_size_factor"] == 3.0
    before = scenes["baseline"]
    assert before.fidelity("point").newton_rtol == 0.0 and before.solver.jacobian_reuse_ratio == 0.2


def test_the_presets_baseline_is_each_bending_case_with_the_fast_of_before(tmp_path):
    """make presets measures the change of the fast preset on all twelve bending cases: its
    baseline must be the case with exactly the fast of before, its ungraded grid (no zones, the
    scene's 8 mm along) and its solver, as the ladder's baseline point has them (and the case must
    ship the new ones)."""
    import dataclasses

    from scenes import load_scene
    from studies import presets

    cases = presets.bending_cases()
    assert len(cases) == 12
    for case in cases:
        path = tmp_path / f"{case.replace('/', '_')}.toml"
        path.write_text(presets.baseline_text(case))
        base, shipped = load_scene(path), load_scene(ROOT / "cases" / f"{case}.toml")
        # the free scenes extrapolate by a parabola; the block's contact kink takes the tangent (base_block.toml)
        predictor = "tangent" if case.endswith("_block") else "quadratic"
        assert (shipped.solver.jacobian_reuse_ratio, shipped.solver.predictor) == (0.0, predictor), case
        assert shipped.fidelity("fast").newton_rtol == 1e-6, case
        assert (base.solver.jacobian_reuse_ratio, base.solver.predictor, base.solver.rtol) == (0.2, "secant", 1e-9)
        # the fast of before is the tetrahedral fast_tet (the block's fast still), ungraded
        tet = shipped.fidelity("fast_tet")
        ungraded = {**tet.mesh, "root_zone_mm": 0.0, "tip_zone_mm": 0.0, "axial_size_factor": 2.0}
        assert base.fidelity("fast") == dataclasses.replace(tet, newton_rtol=0.0, mesh=ungraded), case
        assert shipped.fidelity("fast").element == ("lagrange" if case.endswith("_block") else "serendipity"), case
        assert shipped.mesh_geometry(shipped.fidelity("fast"))["root_zone_mm"] == 1.0, case
        assert shipped.geometry["axial_size_factor"] == 2.0, case
        old = {k: getattr(base.solver, k) for k in ("jacobian_reuse_ratio", "predictor", "rtol")}
        assert base.solver == dataclasses.replace(shipped.solver, **old), case
    fam = pareto.FAMILIES["bending_free"]
    ladder = {label: scene for label, scene, _, _ in pareto.jobs("bending_free", fam, tmp_path)}
    point = load_scene(ladder["baseline"])
    path = tmp_path / "ds10_free_baseline.toml"
    path.write_text(presets.baseline_text("bending/8-10-16_dragon_skin_10_free"))
    base = load_scene(path)
    dims, pdims = base.mesh_geometry(base.fidelity("fast")), point.mesh_geometry(point.fidelity("point"))
    grid = ("root_zone_mm", "tip_zone_mm", "axial_size_factor")
    assert [dims[k] for k in grid] == [pdims.get(k, 0.0) for k in grid] == [0.0, 0.0, 2.0]
    def shape(d):
        return {k: v for k, v in d.items() if k not in MESH_KEYS}
    assert shape(dims) == shape(pdims)
    assert base.fidelity("fast").mesh_size_mm == point.fidelity("point").mesh_size_mm and base.solver == point.solver


def test_presets_compare_pairs_the_runs_of_a_case():
    from studies.presets import compare

    def r(run, key, its, wall):
        return {"case": "bending/x_free", "run": run, "status": "completed", "key": key, "wall_s": wall,
                "newton_iterations": its, "median_newton_per_step": 6}

    (line,) = compare([r("baseline", 100.0, 500, 100.0), r("shipped", 100.001, 200, 45.0)])
    assert line["key_rel_diff"] == pytest.approx(1e-5)
    assert (line["newton_ratio"], line["wall_ratio"]) == (0.4, 0.45)


def test_a_cross_check_reports_its_own_order_and_limit():
    """The hexahedral order study beside the tetrahedral one: its rows (labels cross_<name>_r<r>)
    are not ladder points, and their Richardson order and limit come back exactly on an exact
    expansion."""
    fam = pareto.FAMILIES["bending_free"]
    short, st = fam.cross_checks
    assert st.fidelity == {"cell": "hexahedron"} and st.overlay == short.overlay
    assert st.grid == short.grid == pareto_families.BENDING_GRID != fam.grid
    rows = [{"label": f"cross_{st.name}_r{r}", st.key: 9.0 - 2.0 / r ** 2, "dofs": r, "wall_s": 1.0,
             "newton_iterations": 1} for r in richardson.LEVELS]
    rows.append({"label": "baseline", "p180_kPa": 120.0, "wall_s": 1.0})
    res = pareto.analyse("bending_free", fam, rows)
    first, cc = res["cross_checks"]
    assert first["name"] == short.name and "observed_order" not in first  # no rows of its own: no order
    assert cc["observed_order"] == pytest.approx(2.0, rel=1e-8)
    assert cc["extrapolated"] == pytest.approx(9.0, rel=1e-10)
    assert [p["label"] for p in res["points"]] == ["baseline"]


def test_the_bending_references_take_their_order_from_the_graded_segment(tmp_path):
    """The order of the free-bending and of the block-force reference comes from the 10 mm
    segment on the references' own graded grid: the first study's segment, overlay and steps,
    only the grid differs, so its levels are nested refinements of that grid.  Both families
    share the grid and the study's runs (the same folder)."""
    free, block = pareto.FAMILIES["bending_free"], pareto.FAMILIES["bending_block"]
    st = free.order_study
    assert st is pareto_families.SHORT_GRADED and free.grid == st.grid == pareto_families.GRADED_GRID
    short = pareto_families.SHORT
    assert dataclasses.replace(st, name=short.name, grid=short.grid) == short
    assert block.order_study is st and block.grid == {**pareto_families.GRADED_GRID,
                                                      **pareto_families.BLOCK_REFERENCE_START}
    orders = [{lab: (path.read_text(), folder) for lab, path, folder, _ in pareto.jobs(name, fam, tmp_path / name)
               if lab.startswith("order_")} for name, fam in (("bending_free", free), ("bending_block", block))]
    assert [o[0] for o in orders[0].values()] == [o[0] for o in orders[1].values()]
    assert [o[1].relative_to(tmp_path / "bending_free") for o in orders[0].values()] == \
        [o[1].relative_to(tmp_path / "bending_block") for o in orders[1].values()]
    from fem.scene import load_scene

    levels = {lab: load_scene(path) for lab, path, folder, _ in pareto.jobs("bending_free", free, tmp_path)
              if lab.startswith("order_") and folder.parent.name == st.name}
    assert sorted(levels) == ["order_r1", "order_r2", "order_r3"]
    for lab, sc in levels.items():
        fid = sc.fidelity("point")
        dims = sc.mesh_geometry(fid)
        got = (fid.refine, dims["length_mm"], dims["root_zone_mm"], dims["tip_zone_mm"])
        assert got == (int(lab[-1]), 10.0, 1.0, 1.0), lab


def test_an_order_study_row_of_the_block_family_reads_the_study_quantities():
    """The block family borrows the free segment's order study: its levels' histories have a tip
    angle and no block force, so they are read for the study's quantity (before, the block
    family's own reader raised KeyError 'block_force_N' there and make pareto ended)."""
    hist = [{"pressure_kPa": p, "tip_angle_deg": 0.2 * p, "newton_iterations": 3} for p in (10.0, 20.0, 30.0, 40.0)]
    rec = {"history": hist, "status": "stopped", "wall_s": 1.0}
    fam = pareto.FAMILIES["bending_block"]
    row = pareto.record("order_r2", rec, fam, None)
    assert row["angle_deg_at_40kPa"] == pytest.approx(8.0, rel=1e-12) and "block_force_N_at_75kPa" not in row
    free = pareto.FAMILIES["bending_free"]
    cross = pareto.record(f"cross_{pareto_families.SHORT_HEX.name}_r1", rec, free, None)
    assert set(cross) >= {"angle_deg_at_40kPa"} and "p180_kPa" not in cross
    with pytest.raises(KeyError, match="block_force_N"):
        pareto.record("reference_r2", rec, fam, None)  # a reference level is read for the block force


def test_the_cuff_families_baselines_are_the_shipped_default_and_models_a_b_borrow_the_periodic_order(tmp_path):
    """The periodic chamber and Models A and B run the coarse preset by default: each family's
    baseline must be that preset as shipped (the wall-time ratios are against it).  Models A and
    B take their order from the periodic chamber on a 16 mm grid (the models' own; the same layers
    and chamber section) at refine 1, 2, 3; the periodic chamber, which observes its own on three
    levels of its 8 mm grid, runs the same study as its cross-check, from the same runs: the
    families write the same scene text for them.  On an exact expansion of order 2 Model A's two levels extrapolate
    exactly, with Roache's two-grid factor 3."""
    from scenes import load_scene

    made = {}
    for name in ("cuff_periodic", "cuff_modelA", "cuff_modelB"):
        fam = pareto.FAMILIES[name]
        case = load_scene(fam.case)
        assert case.default_fidelity == "coarse", name
        # each family into its own folder, so the order levels' texts below are two files, not one
        made[name] = {label: path for label, path, _, _ in pareto.jobs(name, fam, tmp_path / name)}
        base = load_scene(made[name]["baseline"])
        assert base.fidelity("point") == case.fidelity("coarse"), name
        assert [s.qoi for s in base.stop] == ["pressure_mmHg"], name
    fam = pareto.FAMILIES["cuff_modelA"]
    jobs, periodic = made["cuff_modelA"], made["cuff_periodic"]
    for r in richardson.LEVELS:
        for model in ("cuff_modelA", "cuff_modelB"):
            assert made[model][f"order_r{r}"] != periodic[f"order_r{r}"]
            assert made[model][f"order_r{r}"].read_text() == periodic[f"order_r{r}"].read_text()
    assert load_scene(periodic["reference_r3"]).fidelity("point").mesh_size_mm == 8.0
    assert pareto.FAMILIES["cuff_periodic"].levels == (1, 2, 3)
    # its references start where the step control landed after seven failed attempts; the shared
    # order study keeps the first step of 0.1 it was measured with
    assert load_scene(periodic["reference_r3"]).fidelity("point").dt_initial == 0.1 / 2**7
    assert load_scene(periodic["order_r1"]).fidelity("point").dt_initial == 0.1
    order = load_scene(jobs["order_r3"])
    assert order.geometry["periodic"] is True and order.fidelity("point").mesh_size_mm == 16.0
    assert order.fidelity("point").refine == 3 and load_scene(jobs["reference_r2"]).fidelity("point").refine == 2
    exact = {r: 20.0 - 4.0 / r ** 2 for r in richardson.LEVELS}  # f(h) = f_inf - c h^2, h = 1 / r
    rows = [{"label": f"order_r{r}", "inflation_mm_at_120mmHg": exact[r]} for r in richardson.LEVELS]
    rows += [{"label": f"reference_r{r}", "inflation_mm_at_120mmHg": 25.0 - 6.0 / r ** 2, "dofs": r, "wall_s": 1.0}
             for r in (1, 2)]
    ref = pareto.analyse("cuff_modelA", fam, rows)["reference"]
    assert ref["order_from"] == "cuff_periodic_h16" and ref["observed_order"] == pytest.approx(2.0, rel=1e-8)
    assert ref["extrapolated"] == pytest.approx(25.0, rel=1e-10) and ref["safety_factor"] == 3.0



def test_an_extra_level_under_way_is_reported_from_its_checkpoint(tmp_path, monkeypatch):
    """A family whose extra level was cut off (its checkpoint left in the level's folder): the
    study reports it under way, with the steps and the load the checkpoint holds, and does not
    count it as a level."""
    import shutil

    from fem.checkpoint import checkpoint_folder

    from helpers import cut_run, variant

    p1 = {"mesh_size_mm": 16.0, "degree": 1, "quadrature_degree": 2, "geometry_order": 1,
          "dt_initial": 0.25, "dt_min": 1e-3, "dt_max": 0.25}
    fam = pareto_families.Family(
        case="cases/cuff/base_cycle.toml", key="inflation_mm_at_120mmHg", qois=pareto_qois.cuff_qois, grid=p1,
        overlay='[geometry]\nchamber_width_mm = 16.0\nchamber_height_mm = 30.0\n\n'
        + pareto.FAMILIES["cuff_chamber"].overlay, ladder=(), reference_solver={"rtol": 1e-9}, levels=(1,),
        extra_levels=(2,))
    monkeypatch.setattr(pareto, "FAMILIES", {"tiny": fam})
    # a run cut after 3 of its steps leaves a checkpoint; planted where refine 2 keeps its own
    cut_run(variant("tube_fiber", dt_initial=0.05, dt_max=0.05), tmp_path, monkeypatch, 3)
    level2 = tmp_path / "pareto" / "runs" / "tiny" / "reference_r2"
    shutil.copytree(checkpoint_folder(tmp_path / "cut"), checkpoint_folder(level2))
    assert pareto.main(["--out", str(tmp_path / "pareto"), "--np", "1"]) == 0
    res = json.loads((tmp_path / "pareto" / "tiny.json").read_text())
    assert res["levels"] == [1] and [u["level"] for u in res["levels_under_way"]] == [2]
    assert res["levels_under_way"][0]["steps"] == 3 and res["levels_under_way"][0]["t"] == pytest.approx(0.15)
    assert "Refine 2 under way" in (tmp_path / "pareto" / "summary.md").read_text()


def test_the_block_references_stop_past_75kPa_and_start_at_half_a_step(tmp_path):
    """The block family's reference levels end at the first step past 76.5 kPa (their quantities
    are read at 25 and 75 kPa) and start at 0.005 of the ramp; its ladder points keep the
    family's stops (to 100 kPa, the deflection curve) and their own steps, and the free family's
    references get no extra stop."""
    from scenes import load_scene

    def stops(name: str, prefix: str) -> dict[str, list[tuple[str, float | None]]]:
        return {lab: [(s["qoi"], s.get("above")) for s in load_scene(path).data["stop"]]
                for lab, path, _, _ in pareto.jobs(name, pareto.FAMILIES[name], tmp_path / name)
                if lab.startswith(prefix)}

    refs = stops("bending_block", "reference_")
    assert sorted(refs) == ["reference_r1", "reference_r2"]
    assert all(("pressure_kPa", 76.5) in s and ("pressure_kPa", 99.999) in s for s in refs.values())
    ladder = stops("bending_block", "")
    assert all(("pressure_kPa", 76.5) not in s for lab, s in ladder.items() if not lab.startswith("reference_"))
    assert all(("pressure_kPa", 76.5) not in s for s in stops("bending_free", "reference_").values())
    block = pareto.FAMILIES["bending_block"]
    scene = tmp_path / "bending_block" / "scenes" / "bending_block" / "reference_r1.toml"
    assert load_scene(scene).data["fidelity"]["point"]["dt_initial"] == 0.005 == block.grid["dt_initial"]


def test_a_row_compares_the_wall_time_without_the_kernels_compiled_in_it():
    """A cold JIT cache charges 20-45 s to whichever run compiles the forms first: the row's
    wall_s leaves it out, and keeps the process's whole time beside it."""
    hist = [{"pressure_kPa": p, "tip_angle_deg": 0.2 * p, "newton_iterations": 3} for p in (10.0, 20.0, 30.0, 40.0)]
    rec = {"history": hist, "status": "stopped", "wall_s": 50.0}
    side = {"wall_s": {"total_s": 48.0, "jit_compile_s": 20.0}, "fidelity": {}, "solver": {"spec": {}}}
    fam = pareto.FAMILIES["bending_block"]
    row = pareto.record("order_r2", rec, fam, side)
    assert (row["wall_s"], row["process_wall_s"], row["jit_compile_s"]) == (30.0, 50.0, 20.0)
    old = pareto.record("order_r2", rec, fam, {**side, "wall_s": {"total_s": 48.0}})  # a sidecar from before
    assert (old["wall_s"], old["jit_compile_s"]) == (50.0, 0.0)
