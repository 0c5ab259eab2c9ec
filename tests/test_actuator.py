"""Bending actuator (geometry/actuator.py, cases/bending/): geometry against hand computation,
bad dimensions, and coarse physics checks of the free-bending and block-force scenes."""

import json

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from geometry import GeometryError, builder, create_mesh

from conftest import cli
from helpers import run, variant

PROFILES = {"8-10-16": 10.0, "8-14-16": 14.0}


def areas(wc, wf, wo, ts, tf):
    """Cross-section areas (mm^2) of the tagged volumes, full section."""
    return {"inner": (wf - 2 * tf) ** 2 - wc ** 2, "fiber": wf ** 2 - (wf - 2 * tf) ** 2,
            "scl": wo * ts, "outer": wo ** 2 - wf ** 2 - wo * ts}


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("half", [True, False])
def test_tagged_volumes_match_cross_sections(profile, half):
    wf = PROFILES[profile]
    dims = {"wc_mm": 8.0, "wf_mm": wf, "wo_mm": 16.0, "length_mm": 100.0, "cap_mm": 5.0,
            "scl_thickness_mm": 1.0, "fiber_layer_mm": 0.5, "half": half}
    mesh, ct, ft, tags = create_mesh("actuator", dims, 4.0, 1)
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)
    f = 0.5 if half else 1.0
    expect = {k: f * a * 100.0 for k, a in areas(8.0, wf, 16.0, 1.0, 0.5).items()}
    expect["cap"] = f * 16.0 ** 2 * 5.0
    assert set(tags.cells) == set(expect)
    for name, v in expect.items():
        got = MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(1.0 * dx(tags.cells[name]))))
        assert got == pytest.approx(v, rel=1e-10), name
    wanted = {"cavity", "base", "tip", "bottom", "tip_bottom", "top", "side"} | ({"sym"} if half else set())
    assert set(tags.facets) == wanted
    # channel walls + its end under the cap: 4 walls of 8 x 100 and the 8 x 8 end
    cavity = MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(1.0 * ds(tags.facets["cavity"]))))
    assert cavity == pytest.approx(f * (4 * 8.0 * 100.0 + 64.0), rel=1e-10)


def test_fixation_segment_and_cube_against_hand_computation():
    """The experiment's 120 mm actuator: fixation 50 + bending 60 + tip 10, and the force-test
    cube (10 mm) beyond the tip.  Volumes, the clamped outer surface of the fixation segment,
    the channel through fixation and bending segments, and the load line at the cube's edge."""
    dims = {"wc_mm": 8.0, "wf_mm": 10.0, "wo_mm": 16.0, "length_mm": 60.0, "cap_mm": 10.0, "fixation_mm": 50.0,
            "cube_mm": 10.0, "scl_thickness_mm": 1.0, "fiber_layer_mm": 0.5, "half": True}
    mesh, ct, ft, tags = create_mesh("actuator", dims, 4.0, 1)
    dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
    ds = ufl.Measure("ds", domain=mesh, subdomain_data=ft)

    def total(form):
        return MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(form)))

    expect = {k: 0.5 * a * 110.0 for k, a in areas(8.0, 10.0, 16.0, 1.0, 0.5).items()}  # fixation + bending
    expect["cap"] = 0.5 * 16.0 ** 2 * 20.0  # tip + cube
    for name, v in expect.items():
        assert total(1.0 * dx(tags.cells[name])) == pytest.approx(v, rel=1e-10), name
    # the clamped outer surface of the fixation segment: bottom + top (half width) + one side
    assert total(1.0 * ds(tags.facets["fixation"])) == pytest.approx(50.0 * (8.0 + 8.0 + 16.0), rel=1e-10)
    # the base at x = -50 is the annulus (the channel is open there, onto the rigid fixture)
    assert total(1.0 * ds(tags.facets["base"])) == pytest.approx(0.5 * (16.0 ** 2 - 8.0 ** 2), rel=1e-10)
    # channel walls over fixation + bending segments, and its end at the tip
    assert total(1.0 * ds(tags.facets["cavity"])) == pytest.approx(0.5 * (4 * 8.0 * 110.0 + 64.0), rel=1e-10)
    assert tags.lines["tip_nose_bottom"] == {"x": 80.0, "y": 0.0}
    x = ufl.SpatialCoordinate(mesh)
    assert total(x[0] * ds(tags.facets["tip"])) / total(1.0 * ds(tags.facets["tip"])) == pytest.approx(80.0)


@pytest.mark.parametrize("dims, needle", [
    ({"wc_mm": 10.0, "wf_mm": 10.0}, "wf_mm = 10.0 must exceed wc_mm"),
    ({"wf_mm": 16.0, "wo_mm": 16.0}, "wo_mm = 16.0 must exceed wf_mm"),
    ({"fiber_layer_mm": 1.0}, "fiber_layer_mm = 1.0 does not fit"),
    ({"wf_mm": 14.0, "scl_thickness_mm": 1.5}, "scl_thickness_mm = 1.5"),
    ({"length_mm": -5.0}, "length_mm"),
    ({"fixation_mm": -1.0}, "fixation_mm = -1.0 must not be negative"),
    ({"cube_mm": float("nan")}, "cube_mm = nan must be a finite number"),
    ({"root_zone_mm": -1.0}, "root_zone_mm = -1.0 must not be negative"),
    ({"root_zone_mm": 30.0, "tip_zone_mm": 30.0}, "root_zone_mm \\+ tip_zone_mm = 60.0 must be below length_mm"),
    ({"zone_size_factor": 3.0, "axial_size_factor": 2.0}, "zone_size_factor = 3.0 must be in"),
])
def test_bad_actuator_dimensions(dims, needle):
    with pytest.raises(GeometryError, match=needle):
        builder("actuator").validate(**dims)


def test_graded_zones_refine_the_axis_at_the_clamp_and_at_the_tip_only():
    """root_zone_mm / tip_zone_mm: the first and last mm of the bending segment meshed at
    zone_size_factor x mesh_size along the axis (here 1 mm), the rest at axial_size_factor x
    mesh_size (8 mm); the volumes stay those of the ungraded grid, and refine = 2 halves every
    axial interval of the graded grid too (nested)."""
    dims = {"length_mm": 21.0, "cap_mm": 4.0, "fiber_layer_mm": 0.5, "half": True, "axial_size_factor": 2.0,
            "root_zone_mm": 2.0, "tip_zone_mm": 2.0, "zone_size_factor": 0.25}
    planes = []
    for r in (1, 2):
        mesh, ct, ft, tags = create_mesh("actuator", dims, 4.0, 1, refine=r)
        dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
        vol = MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(1.0 * dx(tags.cells["fiber"]))))
        assert vol == pytest.approx(0.5 * (10.0 ** 2 - 9.0 ** 2) * 21.0, rel=1e-10)
        x = np.unique(np.round(np.concatenate(MPI.COMM_WORLD.allgather(mesh.geometry.x[:, 0])), 9))
        planes.append(x)
    x = planes[0]
    steps = np.diff(x)
    zone = ((x[:-1] >= 0.0) & (x[1:] <= 2.0 + 1e-9)) | ((x[:-1] >= 19.0 - 1e-9) & (x[1:] <= 21.0 + 1e-9))
    middle = (x[:-1] >= 2.0 - 1e-9) & (x[1:] <= 19.0 + 1e-9)
    assert zone.sum() >= 4 and steps[zone].max() <= 1.0 + 1e-9
    assert middle.sum() == 3 and steps[middle] == pytest.approx(17.0 / 3.0)  # ceil(17 / 8) intervals
    assert {0.0, 2.0, 19.0, 21.0} <= set(np.round(x, 9))
    assert len(planes[1]) == 2 * len(planes[0]) - 1  # every interval halved
    with pytest.raises(GeometryError, match="root_zone_mm"):
        builder("actuator").validate(**{**dims, "root_zone_mm": -2.0})


def test_a_fidelity_grades_its_own_mesh_and_the_geometry_keeps_its_own():
    """The bending presets grade their meshes ([fidelity.*] mesh = {...} in base_free.toml): both
    put section planes at 1 and 59 mm with 0.5 mm elements beside them, fast with 11.6 mm
    elements along the middle (axial_size_factor 3) and accurate with 7.25 mm (the scene's 2).
    The scene's geometry alone, meshed at the same size, has neither plane."""
    from fem.scene import load_scene

    scene = load_scene("cases/bending/8-10-16_dragon_skin_10_free.toml")
    planes = {}
    for name in ("fast", "accurate", "geometry"):
        fid = scene.fidelity("fast" if name == "geometry" else name)
        dims = scene.geometry if name == "geometry" else scene.mesh_geometry(fid)
        mesh, _, _, _ = create_mesh(scene.geometry_builder, dims, fid.mesh_size_mm, fid.geometry_order)
        planes[name] = np.unique(np.round(np.concatenate(MPI.COMM_WORLD.allgather(mesh.geometry.x[:, 0])), 9))
    for name, middle in (("fast", 58.0 / 5), ("accurate", 58.0 / 8)):
        assert {0.5, 1.0, 59.0, 59.5} <= set(planes[name]), name
        steps = np.diff(planes[name][planes[name] <= 60.0])
        assert steps.min() == pytest.approx(0.5) and steps.max() == pytest.approx(middle), name
    assert not {0.5, 1.0, 59.0, 59.5} & set(planes["geometry"])
    assert np.diff(planes["geometry"]).min() > 3.0


def test_bad_dimension_in_a_scene_is_one_line(tmp_path):
    text = open("cases/bending/base_free.toml").read()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("wf_mm = 10.0", "wf_mm = 7.0"))
    proc = cli("run", str(bad), "--out", str(tmp_path / "r"))
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0
    assert "wf_mm = 7.0 must exceed wc_mm" in proc.stderr and not (tmp_path / "r").exists()


def test_hoop_fiber_direction_is_tangent_to_the_square():
    from fem.fibers import fiber_direction

    mesh, ct, ft, tags = create_mesh("actuator", {"half": True}, 4.0, 1)
    x = ufl.SpatialCoordinate(mesh)
    a0 = fiber_direction("square_hoop_x", x, 0.0, {"wo_mm": 16.0})
    pts = np.array([[50.0, 8.0 + 4.75, 1.0], [50.0, 8.0 + 1.0, 4.75], [50.0, 8.0 - 4.75, 2.0]])
    expect = np.array([[0, 0, 1], [0, 1, 0], [0, 0, 1]], dtype=float)  # top: z, side: y, bottom: z
    V = fem.VectorFunctionSpace(mesh, ("DG", 0))
    f = fem.Function(V)
    f.interpolate(fem.Expression(a0, V.element.interpolation_points()))
    from dolfinx import geometry as dgeo

    tree = dgeo.BoundingBoxTree(mesh, 3)
    for p, e in zip(pts, expect):
        cells = dgeo.compute_colliding_cells(mesh, dgeo.compute_collisions(tree, p), p)
        cell = cells.links(0)[:1] if hasattr(cells, "links") else np.asarray(cells)[:1]
        np.testing.assert_allclose(f.eval(p, cell), e, atol=1e-12)


def test_helix_lead_tilts_the_hoop_by_the_pitch_angle():
    """lead_mm = +-0.4 on the wf = 10 wall: the thread advances 0.4 mm per 40 mm turn, so a0 has
    the axial component sin(atan(0.4 / 40)) with the sign of the lead (the double helix)."""
    from fem.fibers import fiber_direction, helix_angle_deg

    geo = {"wo_mm": 16.0, "wf_mm": 10.0}
    assert helix_angle_deg("square_hoop_x", 0.4, geo) == pytest.approx(np.degrees(np.arctan(0.01)), rel=1e-14)
    mesh, ct, ft, tags = create_mesh("actuator", {"half": True}, 4.0, 1)
    x = ufl.SpatialCoordinate(mesh)
    V = fem.VectorFunctionSpace(mesh, ("DG", 0))
    for lead in (0.4, -0.4):
        f = fem.Function(V)
        f.interpolate(fem.Expression(fiber_direction("square_hoop_x", x, 0.0, geo, lead),
                                     V.element.interpolation_points()))
        a = f.x.array.reshape(-1, 3)
        np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, rtol=1e-12)
        np.testing.assert_allclose(a[:, 0], np.sign(lead) * np.sin(np.arctan(0.01)), rtol=1e-12)
    with pytest.raises(Exception, match="lead_mm"):
        helix_angle_deg("x", 0.4, geo)


def coarse(name, p_kPa, mesh_size_mm=4.0, edit=None, **edits):
    """The scene ``name`` to p_kPa at 4 mm in large steps (an ``edit(d)`` of its data too), on the
    ungraded grid these tests were measured on (the fast preset's own zones left out)."""
    extra = edit

    def edit(d):
        d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, p_kPa]]
        d["fidelity"]["fast"].update(mesh_size_mm=mesh_size_mm, dt_initial=0.25, dt_max=0.5)
        d["fidelity"]["fast"].pop("mesh", None)
        d["geometry"].update(axial_size_factor=3.0)
        for k, v in edits.items():
            d["geometry"][k] = v
        if not d["geometry"].get("half", True):  # the full model has no symmetry plane
            d["bc"] = [b for b in d["bc"] if b.get("name") != "symmetry"]
        if extra is not None:
            extra(d)
    return variant(f"bending/{name}", edit=edit)


@pytest.mark.slow
def test_coarse_free_bending_bends_toward_the_scl_and_8_14_16_bends_more(tmp_path):
    """EcoFlex at 10 kPa: measured 33.76 deg as 8-10-16 and 49.72 deg (47 % more) as 8-14-16 at
    4 mm.  The fast runs of make bending show the inner-compression gap opening with pressure:
    Dragon Skin 10 at 20 / 40 / 60 kPa bends 2 / 31 / 54 % more as 8-14-16, EcoFlex at 20 kPa
    37 % more; the test asks for 20 %."""
    a = run(coarse("8-10-16_ecoflex_0030_free", 10.0), tmp_path, "a")
    b = run(coarse("8-14-16_ecoflex_0030_free", 10.0), tmp_path, "b")
    assert a.status == b.status == "completed"
    ang_a, ang_b = a.steps[-1]["tip_angle_deg"], b.steps[-1]["tip_angle_deg"]
    assert ang_a > 20.0 and a.steps[-1]["tip_uy_mm"] < 0  # the tip goes down, toward the SCL
    assert ang_b > 1.2 * ang_a  # inner compression: the wider fiber wall bends more


@pytest.mark.slow
def test_half_and_full_model_agree(tmp_path):
    """Within 1 %.  The two meshes are not mirror images (the transfinite tets split each hex
    cell in one fixed orientation), so they agree to discretization error.  On the 60 mm
    actuator with the Marechal silicone: 1.04 % at 3 mm across (half 14.951 deg, full 14.796 deg
    at 15 kPa); the test runs 2.5 mm across with the same 9 mm along the axis."""
    half = run(coarse("8-10-16_dragon_skin_10_free", 15.0, 2.5, axial_size_factor=3.6), tmp_path, "h")
    full = run(coarse("8-10-16_dragon_skin_10_free", 15.0, 2.5, half=False, axial_size_factor=3.6), tmp_path, "f")
    assert full.status == half.status == "completed"
    assert full.steps[-1]["tip_angle_deg"] == pytest.approx(half.steps[-1]["tip_angle_deg"], rel=1e-2)


@pytest.mark.slow
def test_coarse_block_force_pushes_and_deflects(tmp_path):
    s = run(coarse("8-10-16_dragon_skin_10_block", 20.0), tmp_path, "blk")
    assert s.status == "completed"
    last = s.steps[-1]
    assert last["block_force_N"] > 0.05 and last["max_deflection_mm"] > 0.05
    forces = [r["block_force_N"] for r in s.steps]
    assert all(f2 > f1 for f1, f2 in zip(forces, forces[1:]))  # grows with pressure
    line = (s.folder / "max_deflection_mm_line.csv").read_text().splitlines()
    assert line[0].startswith("step,t,X_mm") and len(line) > 10


@pytest.mark.slow
@pytest.mark.mpi
def test_free_bending_one_and_two_ranks_agree(tmp_path):
    import os

    scene = tmp_path / "s.toml"
    base = os.path.abspath("cases/bending/8-10-16_dragon_skin_10_free.toml")
    scene.write_text(f'[scene]\nextends = "{base}"\nname = "np_check"\n'
                     '\n[fidelity.fast]\nmesh_size_mm = 4.0\ndt_initial = 0.25\ndt_max = 0.5\n'
                     '\n[geometry]\naxial_size_factor = 3.0\n'
                     '\n[[pressure]]\nsurfaces = ["cavity"]\nunit = "kPa"\npath = [[0.0, 0.0], [1.0, 10.0]]\n')
    out = {}
    for ranks in (1, 2):
        proc = cli("run", str(scene), "--out", str(tmp_path / f"np{ranks}"), "--no-render", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        out[ranks] = json.loads((tmp_path / f"np{ranks}" / "history.json").read_text())["steps"][-1]
    assert out[1]["tip_angle_deg"] == pytest.approx(out[2]["tip_angle_deg"], rel=1e-6)


def _threads(E_MPa: float, toe_I4: float):
    def edit(d):
        d["materials"]["fiber"]["fibers"] = [
            {"E_MPa": E_MPa, "direction": "square_hoop_x", "lead_mm": lead, "toe_I4": toe_I4} for lead in (0.4, -0.4)]
        d["solver"]["max_it"] = 25
    return edit


@pytest.mark.slow
def test_newton_converges_at_a_1e5_stiffness_contrast(tmp_path):
    """Cotton threads of 2 GPa in EcoFlex 00-30 (mu0 = 20 kPa): a stiffness contrast of 1e5.  With
    the sharp tension-only law the first step does not converge (measured on the 60 mm fast
    scene: 0.02 kPa, max_it 25, the residual in the fiber layer, slack continuation included);
    with a toe (toe_I4 = 0.01: the threads straighten over 0.5 % strain) Newton converges.  The
    threads are then nearly inextensible, as the shipped 37 MPa (1850 mu0) surrogate already is:
    the tip angle agrees with that surrogate's (same toe) within 3 %.  Measured to 10 kPa (the
    test): 33.658 against 33.735 deg (-0.23 %), 90 Newton iterations in 8 steps against 69 in 6;
    to 20 kPa: 82.81 against 83.93 deg (-1.34 %), 575 in 61 against 311 in 40 (with the earlier
    slack continuation, which blended only the compressed branch, 82.83 deg, 577 in 61)."""
    stiff = run(coarse("8-10-16_ecoflex_0030_free", 10.0, edit=_threads(2000.0, 0.01)), tmp_path, "stiff")
    soft = run(coarse("8-10-16_ecoflex_0030_free", 10.0, edit=_threads(37.0, 0.01)), tmp_path, "soft")
    assert stiff.status == soft.status == "completed", (stiff.message, soft.message)
    a, b = stiff.steps[-1]["tip_angle_deg"], soft.steps[-1]["tip_angle_deg"]
    its = [r["newton_iterations"] for r in stiff.steps]
    print(f"2 GPa {a:.4f} deg, 37 MPa {b:.4f} deg ({a / b - 1:+.2%}); Newton {sum(its)} in {len(its)} steps, "
          f"37 MPa {sum(r['newton_iterations'] for r in soft.steps)} in {len(soft.steps)}")
    assert a > 20.0 and a == pytest.approx(b, rel=0.03)
