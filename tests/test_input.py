"""The bad-input suite: one table per family of input, each row a scene variant or a command line.

Every row runs ``fem run`` in-process (``fem.cli.main``, what ``python -m fem`` calls) onto an
``--out`` that already holds a complete earlier result, and asserts exit code 2, exactly one
``error:`` line naming the field, and that nothing in ``--out`` or beside it changed (the
earlier result, the scene file, no lock or partial folder).  Three checks go through a real
subprocess, as a user's shell would (``test_*_as_a_user``).
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from conftest import ROOT, cli
from helpers import scene_data

TUBE = ROOT / "cases" / "tube_neohooke.toml"
LEG = ROOT / "cases" / "cuff" / "leg_chamber_sylgard184.toml"
ACTUATOR = ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_free.toml"
MAT = 'law = "neo_hookean"\nmu_MPa = 0.1'


def tube(edit: Callable[[str], str]) -> Callable[[], str]:
    return lambda: edit(TUBE.read_text())


def child(base: Path, text: str, head: str = "") -> Callable[[], str]:
    """A scene extending a shipped one (absolute path) with ``head`` in its [scene] and ``text`` after."""
    return lambda: f'[scene]\nextends = "{base}"\nname = "variant"\n{head}\n{text}'


# family -> row -> (scene text, extra command-line arguments, what the one line must contain)
FILES = {
    "malformed": (tube(lambda t: t.replace("[geometry]", "[geometry")), [], "malformed TOML"),
    "unknown_section": (tube(lambda t: t + "\n[plot]\ncolour = 1\n"), [], "scene.plot: unknown section"),
    "unknown_scene_key": (tube(lambda t: t.replace('fidelity = "fast"', 'fidelity = "fast"\nauthor = "me"', 1)), [],
                          "scene.scene.author: unknown key"),
    "bad_time_unit": (tube(lambda t: t.replace('fidelity = "fast"', 'fidelity = "fast"\ntime_unit = "h"', 1)), [],
                      "scene.scene.time_unit"),
    "no_load": (tube(lambda t: t.replace('[[pressure]]\nsurfaces = ["inner"]\nunit = "kPa"\n'
                                         'path = [[0.0, 0.0], [1.0, 45.0]]\n', "")), [],
                "scene.pressure: the scene has no load"),
    "unknown_fidelity": (tube(lambda t: t), ["--fidelity", "ultra"], "--fidelity ultra"),
    "bad_append": (child(TUBE, "", head='append = ["materials"]'), [], "scene.scene.append"),
}
GEOMETRY = {
    "leg_bone_outside_muscle": (child(LEG, "[geometry]\nbone_radius_mm = 55.0\n"), [],
                                "geometry.bone_radius_mm = 55.0 must be less than the muscle's outer radius"),
    "leg_chamber_around_the_leg": (child(LEG, "[geometry]\nchamber_height_mm = 400.0\n"), [],
                                   "geometry.chamber_height_mm = 400.0 with two seams of 5.0 mm"),
    "unknown_key": (tube(lambda t: t.replace("sector_deg = 90.0", "sector_deg = 90.0\nwall_colour = 3.0")), [],
                    "scene.geometry.wall_colour: unknown key for builder 'tube'"),
    "wrong_type": (tube(lambda t: t.replace("inner_radius_mm = 10.0", 'inner_radius_mm = "ten"')), [],
                   "scene.geometry.inner_radius_mm"),
    "non_nesting": (tube(lambda t: t.replace("outer_radius_mm = 20.0", "outer_radius_mm = 8.0")), [],
                    "outer_radius_mm = 8.0 must exceed inner_radius_mm"),
    "negative_dimension": (tube(lambda t: t.replace("height_mm = 2.0", "height_mm = -2.0")), [], "height_mm = -2.0"),
    "infinite_radius": (tube(lambda t: t.replace("outer_radius_mm = 20.0", "outer_radius_mm = inf")), [],
                        "scene.geometry.outer_radius_mm"),
    "unknown_builder": (tube(lambda t: t.replace('builder = "tube"', 'builder = "torus"')), [],
                        "unknown builder 'torus'"),
    "mesh_size_in_geometry": (tube(lambda t: t.replace("height_mm = 2.0", "height_mm = 2.0\nmesh_size_mm = 1.0")), [],
                              "scene.geometry.mesh_size_mm: the mesh size belongs to [fidelity.<name>]"),
    "negative_mesh_size": (tube(lambda t: t.replace("mesh_size_mm = 1.6", "mesh_size_mm = -1.0")), [],
                           "scene.fidelity.fast.mesh_size_mm"),
    # a quadratic mesh coarser than the inner wall's curvature folds over (measured: 1 of 489 cells)
    "folded_curved_cells": (tube(lambda t: t.replace("inner_radius_mm = 10.0", "inner_radius_mm = 2.0")
                                 .replace("outer_radius_mm = 20.0", "outer_radius_mm = 5.0")
                                 .replace("height_mm = 2.0", "height_mm = 60.0")
                                 .replace("mesh_size_mm = 1.6", "mesh_size_mm = 3.0")), [],
                            "scene.fidelity.fast.mesh_size_mm = 3.0: "),
    "unknown_formulation": (tube(lambda t: t.replace("mesh_size_mm = 1.6",
                                                     'mesh_size_mm = 1.6\nformulation = "hybrid"')), [],
                            "scene.fidelity.fast.formulation: 'hybrid' must be 'displacement' or 'mixed'"),
    "mixed_needs_p2": (tube(lambda t: t.replace("mesh_size_mm = 1.6", 'mesh_size_mm = 1.6\nformulation = "mixed"')
                            .replace("degree = 2", "degree = 1", 1)), [],
                       "scene.fidelity.fast.degree: 1: the mixed formulation is Taylor-Hood P2/P1"),
    "tiny_mesh_size": (tube(lambda t: t.replace("mesh_size_mm = 1.6", "mesh_size_mm = 0.03")), [],
                       "scene.fidelity.fast.mesh_size_mm = 0.03: about"),
    "fiber_layer_too_thick": (child(ACTUATOR, "[geometry]\nfiber_layer_mm = 1.0\n"), [],
                              "geometry.fiber_layer_mm = 1.0 does not fit"),
    "actuator_cap_zero": (child(ACTUATOR, "[geometry]\ncap_mm = 0.0\n"), [], "geometry.cap_mm = 0.0 must be positive"),
}
MATERIALS = {
    "negative_modulus": (tube(lambda t: t.replace("mu_MPa = 0.1", "mu_MPa = -0.1")), [],
                         "scene.materials.wall.mu_MPa: neo_hookean.mu_MPa = -0.1 MPa is below its minimum"),
    "unknown_preset": (tube(lambda t: t.replace(MAT, 'preset = "unobtainium"')), [],
                       "unknown material preset 'unobtainium'"),
    "unknown_law": (tube(lambda t: t.replace('law = "neo_hookean"', 'law = "mooney"')), [],
                    "unknown material law 'mooney'"),
    "unknown_law_key": (tube(lambda t: t.replace(MAT, MAT + "\nC10_MPa = 0.05")), [],
                        "scene.materials.wall.C10_MPa: unknown key for law 'neo_hookean' (expected mu_MPa)"),
    "missing_law_key": (tube(lambda t: t.replace(MAT, 'law = "power_law"\na_kPa = 10.0\nb = 0.5\nc_kPa = 1.0')), [],
                        "scene.materials.wall.d: missing"),
    "yeoh_strings": (tube(lambda t: t.replace(MAT, 'law = "yeoh"\nC_MPa = ["a", 0.1]')), [],
                     "scene.materials.wall.C_MPa: ['a', 0.1] must be a list of numbers"),
    "yeoh_scalar": (tube(lambda t: t.replace(MAT, 'law = "yeoh"\nC_MPa = 0.1')), [],
                    "scene.materials.wall.C_MPa: 0.1 must be a list of numbers"),
    "preset_and_law": (tube(lambda t: t.replace(MAT, MAT + '\npreset = "yeoh_a15"')), [],
                       "give exactly one of 'law'"),
    "no_volumetric": (tube(lambda t: t.replace("kappa_over_mu = 100.0", "")), [], "kappa_over_mu"),
    "stress_scale_range": (tube(lambda t: t.replace(MAT, MAT + "\nstress_scale = 20.0")), [],
                           "scene.materials.wall.stress_scale"),
    "refuse_unstable": (tube(lambda t: t.replace(MAT, 'preset = "yeoh_a10"\non_unstable = "refuse"')), [],
                        "not Drucker-stable (unstable in"),
    "unknown_region": (tube(lambda t: t.replace("[materials.wall]", "[materials.lumen]")), [],
                       "scene.materials.lumen: no such volume (geometry has wall)"),
    "fiber_direction": (tube(lambda t: t.replace(MAT, MAT + '\nfibers = [{E_MPa = 1.0, direction = "spiral"}]')), [],
                        "scene.materials.wall.fibers[0].direction: unknown field 'spiral'"),
    "fiber_toe_range": (tube(lambda t: t.replace(MAT, MAT + '\nfibers = [{E_MPa = 1.0, direction = "z", '
                                                       'toe_I4 = 0.5}]')), [],
                        "scene.materials.wall.fibers[0].toe_I4: 0.5 must be in [0, 0.05]"),
    "fiber_toe_not_tension_only": (tube(lambda t: t.replace(MAT, MAT + '\nfibers = [{E_MPa = 1.0, direction = '
                                                                  '"z", tension_only = false, toe_I4 = 1e-3}]')),
                                   [], "scene.materials.wall.fibers[0].toe_I4: a toe is for a tension_only family"),
}
LOADS = {
    "bad_unit": (tube(lambda t: t.replace('unit = "kPa"', 'unit = "bar"')), [], "scene.pressure[0].unit"),
    "unknown_surface": (tube(lambda t: t.replace('surfaces = ["inner"]', 'surfaces = ["lumen"]')), [],
                        "scene.pressure[0].surfaces: no surface 'lumen' (geometry 'tube' has inner"),
    "empty_surfaces": (tube(lambda t: t.replace('surfaces = ["inner"]', "surfaces = []")), [],
                       "scene.pressure[0].surfaces"),
    "bad_control": (tube(lambda t: t.replace('unit = "kPa"', 'unit = "kPa"\ncontrol = "flow"')), [],
                    "scene.pressure[0].control"),
    "volume_with_pressure_path": (tube(lambda t: t.replace('unit = "kPa"', 'unit = "kPa"\ncontrol = "volume"')), [],
                                  "scene.pressure[0].path: does not belong to control = 'volume'"),
    "volume_from_nonzero": (tube(lambda t: t.replace("path = [[0.0, 0.0], [1.0, 45.0]]",
                                                     'control = "volume"\nadded_volume_mL = [[0.0, 1.0], [1.0, 2.0]]')),
                            [], "must start from 0 added volume"),
    "nan_in_path": (tube(lambda t: t.replace("[1.0, 45.0]", "[1.0, nan]")), [], "scene.pressure[0].path"),
    "inf_in_path": (tube(lambda t: t.replace("[1.0, 45.0]", "[1.0, inf]")), [], "scene.pressure[0].path"),
    "decreasing_times": (tube(lambda t: t.replace("[[0.0, 0.0], [1.0, 45.0]]",
                                                  "[[0.0, 0.0], [1.0, 45.0], [0.5, 9.0]]")),
                         [], "must start at 0 and not decrease"),
    "empty_fix": (tube(lambda t: t.replace('fix = ["x"]', "fix = []", 1)), [], "scene.bc[0].fix"),
    "bc_unknown_surface": (tube(lambda t: t.replace('surfaces = ["sym_x"]', 'surfaces = ["sym_z"]')), [],
                           "scene.bc[0].surfaces: no surface 'sym_z'"),
    "bc_unknown_line": (tube(lambda t: t.replace('surfaces = ["sym_x"]', 'line = "axis"')), [],
                        "scene.bc[0].line: no line 'axis' (geometry has none)"),
    "contact_bad_penalty": (tube(lambda t: t + '\n[contact]\nsurface = "outer"\ngap_mm = 1.0\n'
                                 'penalty_MPa_per_mm = -5.0\n'),
                            [], "scene.contact.penalty_MPa_per_mm"),
    "contact_unknown_surface": (tube(lambda t: t + '\n[contact]\nsurface = "skin"\ngap_mm = 1.0\n'
                                     'penalty_MPa_per_mm = 5.0\n'), [], "scene.contact.surface: no surface 'skin'"),
}
QUANTITIES = {
    "repeated_qoi": (tube(lambda t: t + '\n[[qoi]]\nname = "inner_radius_mm"\nkind = "mean_radius"\n'
                          'surface = "outer"\n'), [], "declared twice"),
    "unknown_kind": (tube(lambda t: t + '\n[[qoi]]\nname = "twist_deg"\nkind = "twist"\n'), [],
                     "scene.qoi[2].kind: unknown 'twist'"),
    "qoi_without_surface": (tube(lambda t: t + '\n[[qoi]]\nname = "r_mm"\nkind = "mean_radius"\n'), [],
                            "scene.qoi[2].surface: missing (a mean_radius QoI needs its surface)"),
    "qoi_unknown_line": (tube(lambda t: t + '\n[[qoi]]\nname = "sag_mm"\nkind = "line_deflection"\nline = "axis"\n'
                              'axes = "y"\n'), [], "scene.qoi[2].line: no line 'axis'"),
    "reaction_unknown_bc": (tube(lambda t: t + '\n[[qoi]]\nname = "f_N"\nkind = "reaction"\nbc = "clamp"\n'
                                 'axes = "x"\n'),
                            [], "scene.qoi[2].bc: no [[bc]] named 'clamp'"),
    "nan_stop": (tube(lambda t: t + '\n[[stop]]\nqoi = "inner_radius_mm"\nabove = nan\n'), [], "scene.stop[0].above"),
    "stop_unknown_qoi": (tube(lambda t: t + '\n[[stop]]\nqoi = "tip_angle_deg"\nabove = 90.0\n'), [],
                         "scene.stop[0].qoi: 'tip_angle_deg' is not a declared [[qoi]]"),
    "interface_patch_without_point": (child(LEG, '[[qoi]]\nname = "fsr_kPa"\nkind = "interface"\n'
                                                 'surface = "skin_contact"\nregions = ["skin"]\naxes = "patch"\n',
                                            head='append = ["qoi"]'), [],
                                      "scene.qoi[11].at_mm: a patch needs at_mm"),
    "interface_two_regions": (child(LEG, '[[qoi]]\nname = "f_N"\nkind = "interface"\nsurface = "skin_contact"\n'
                                         'regions = ["skin", "medium"]\naxes = "force"\n', head='append = ["qoi"]'),
                              [], "scene.qoi[11].regions: give the one region"),
    "interface_unknown_axes": (child(LEG, '[[qoi]]\nname = "f_N"\nkind = "interface"\nsurface = "skin_contact"\n'
                                          'regions = ["skin"]\naxes = "shear"\n', head='append = ["qoi"]'),
                               [], "scene.qoi[11].axes: 'shear' must be one of"),
    "pressure_of_unloaded_surface": (child(LEG, '[[qoi]]\nname = "p_mmHg"\nkind = "pressure"\n'
                                                'surface = "skin_contact"\n', head='append = ["qoi"]'),
                                     [], "scene.qoi[11].surface: no [[pressure]] load acts on 'skin_contact'"),
}
SOLVER = {
    "max_it_zero": (tube(lambda t: t + "\n[solver]\nmax_it = 0\n"), [], "scene.solver.max_it"),
    "easy_above_max": (tube(lambda t: t + "\n[solver]\nmax_it = 4\neasy_iterations = 6\n"), [],
                       "scene.solver.easy_iterations"),
    "bad_linear": (tube(lambda t: t + '\n[solver]\nlinear = "cholmod"\n'), [], "scene.solver.linear"),
    "unknown_continuation": (tube(lambda t: t + '\n[solver]\ncontinuation = "spline"\n'), [],
                             "scene.solver.continuation: 'spline' must be 'load', 'arc_length' or 'volume'"),
    "volume_without_cavity": (tube(lambda t: t + '\n[solver]\ncontinuation = "volume"\n'), [],
                              "scene.solver.continuation: 'volume' needs a [[pressure]] with control = 'volume'"),
    "volume_cavity_by_load": (tube(lambda t: t.replace(
        "path = [[0.0, 0.0], [1.0, 45.0]]", 'control = "volume"\nadded_volume_mL = [[0.0, 0.0], [1.0, 2.0]]')),
                              [], "scene.solver.continuation: scene.pressure[0] is volume-controlled: its path is "
                                  "followed by continuation = 'volume'"),
    "plate_travel_backwards": (tube(lambda t: t + '\n[contact]\nsurface = "top"\ngap_mm = 0.0\n'
                                             'penalty_MPa_per_mm = 100.0\n'
                                             'travel_mm = [[0.0, 0.0], [1.0, 1.0], [0.5, 2.0]]\n'),
                               [], "scene.contact.travel_mm: times [0.0, 1.0, 0.5] must be two or more"),
    "negative_viscosity": (tube(lambda t: t + "\n[solver]\nstabilization_viscosity_MPa_s = -1e-3\n"), [],
                           "scene.solver.stabilization_viscosity_MPa_s: -0.001 must be in [0, 1e3] MPa s"),
    "viscosity_with_arc_length": (
        tube(lambda t: t + '\n[solver]\nstabilization_viscosity_MPa_s = 1e-3\ncontinuation = "arc_length"\n'), [],
        "scene.solver.stabilization_viscosity_MPa_s: regularizes load steps; continuation = 'arc_length'"),
    "viscosity_with_eigenvalues": (
        tube(lambda t: t + "\n[solver]\nstabilization_viscosity_MPa_s = 1e-3\nstability_eigenvalues = 2\n"), [],
        "scene.solver.stabilization_viscosity_MPa_s: the stability monitor"),
    "too_many_eigenvalues": (tube(lambda t: t + "\n[solver]\nstability_eigenvalues = 50\n"), [],
                             "scene.solver.stability_eigenvalues: 50 must be in 0..20"),
    "antisymmetric_without_eigenvalues": (tube(lambda t: t + '\n[solver]\nstability_antisymmetric_bc = "sym"\n'), [],
                                          "scene.solver.stability_antisymmetric_bc: needs stability_eigenvalues > 0"),
    "antisymmetric_unknown_bc": (
        tube(lambda t: t + '\n[solver]\nstability_eigenvalues = 1\nstability_antisymmetric_bc = "sym"\n'), [],
        "scene.solver.stability_antisymmetric_bc: 'sym' must name one [[bc]]"),
    "eigenvalue_stop_without_stability": (
        tube(lambda t: t + '\n[[stop]]\nqoi = "tangent_eigenvalue_min_MPa_mm2"\nbelow = 0.0\n'), [],
        "scene.stop[0].qoi: 'tangent_eigenvalue_min_MPa_mm2' is not a declared [[qoi]]"),
    "negative_weight_quadrature": (tube(lambda t: t.replace("quadrature_degree = 4", "quadrature_degree = 3", 1)), [],
                                   "scene.fidelity.fast.quadrature_degree: 3: this tetrahedron rule has a negative"),
    "unknown_predictor": (tube(lambda t: t + '\n[solver]\npredictor = "cubic"\n'), [],
                          "scene.solver.predictor: 'cubic' must be 'secant', 'tangent', 'quadratic' or 'none'"),
    "newton_rtol_too_loose": (tube(lambda t: t.replace("quadrature_degree = 4",
                                                       "quadrature_degree = 4\nnewton_rtol = 0.5", 1)), [],
                              "scene.fidelity.fast.newton_rtol: 0.5 must be 0"),
    "refine_not_integer": (tube(lambda t: t.replace("quadrature_degree = 4", "quadrature_degree = 4\nrefine = 1.5", 1)),
                           [], "scene.fidelity.fast.refine"),
    "refine_unstructured": (tube(lambda t: t.replace("quadrature_degree = 4", "quadrature_degree = 4\nrefine = 2", 1)),
                            [], "scene.fidelity.fast.refine = 2: geometry 'tube' is meshed unstructured"),
    "mesh_key_unstructured": (tube(lambda t: t.replace("quadrature_degree = 4",
                                                       "quadrature_degree = 4\nmesh = { root_zone_mm = 1.0 }", 1)),
                              [], "scene.fidelity.fast.mesh.root_zone_mm: geometry 'tube' has no such key"),
    "mesh_key_unknown": (tube(lambda t: t.replace("quadrature_degree = 4",
                                                  "quadrature_degree = 4\nmesh = { wc_mm = 1.0 }", 1)),
                         [], "scene.fidelity.fast.mesh.wc_mm: not a meshing key"),
    "mesh_key_not_a_number": (tube(lambda t: t.replace("quadrature_degree = 4",
                                                       "quadrature_degree = 4\nmesh = { tip_zone_mm = \"1\" }", 1)),
                              [], "scene.fidelity.fast.mesh.tip_zone_mm: '1' is not a finite number"),
    "refine_parts_unknown_part": (child(ACTUATOR, "[fidelity.fast]\nmesh = { refine_parts = { walls = 2 } }\n"), [],
                                  "scene.fidelity.fast.mesh: geometry.refine_parts.walls: no such part"),
    "refine_parts_not_integer": (child(ACTUATOR, "[fidelity.fast]\nmesh = { refine_parts = { layers = 1.5 } }\n"),
                                 [], "scene.fidelity.fast.mesh.refine_parts: {'layers': 1.5} must be a table"),
    "petsc_unknown_type": (tube(lambda t: t), ["--petsc", "ksp_type=nonsense"], "PETSc refused the solver options"),
    "petsc_unknown_key": (tube(lambda t: t), ["--petsc", "snes_monitr="], "--petsc snes_monitr: not an option"),
    "petsc_jacobi_preonly": (tube(lambda t: t), ["--petsc", "pc_type=jacobi"],
                             "--petsc pc_type=jacobi: with ksp_type=preonly"),
    "petsc_no_value": (tube(lambda t: t), ["--petsc", "ksp_type"], "--petsc 'ksp_type': expected KEY=VALUE"),
    "bddc_on_the_mixed_formulation": (
        tube(lambda t: t.replace("[fidelity.fast]", '[fidelity.fast]\nformulation = "mixed"', 1)
             + '\n[solver]\nlinear = "bddc"\n'), [],
        "scene.fidelity.fast.formulation: 'mixed' with scene.solver.linear = 'bddc'"),
    "bddc_on_a_mixed_region": (
        tube(lambda t: t.replace("[materials.wall]", '[materials.wall]\nformulation = "mixed"', 1)
             + '\n[solver]\nlinear = "bddc"\n'), [],
        "scene.materials.wall.formulation: 'mixed' with scene.solver.linear = 'bddc'"),
    "petsc_bddc_without_subdomains": (tube(lambda t: t), ["--petsc", "pc_type=bddc", "--petsc", "ksp_type=fgmres"],
                                      "--petsc pc_type=bddc: needs the subdomain matrices"),
}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    """A complete result of the tube, made once: every refused run targets a copy of it."""
    from fem.run import run_scene

    out = tmp_path_factory.mktemp("earlier") / "run"
    assert run_scene(TUBE, out=out, quiet=True, fields=False, render=False).ok
    return out


def snapshot(root: Path) -> list[tuple[str, str]]:
    return sorted((str(p.relative_to(root)), hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir")
                  for p in root.rglob("*"))


def refused(row: tuple, tmp_path: Path, earlier: Path, capsys) -> None:
    from fem.cli import main

    text, args, needle = row
    scene = tmp_path / "scene.toml"
    scene.write_bytes(text().encode())
    out = tmp_path / "results" / "run"
    shutil.copytree(earlier, out)
    before = snapshot(tmp_path)
    capsys.readouterr()
    code = main(["run", str(scene), "--out", str(out), "--quiet", "--no-render", *args])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert needle in lines[0], lines[0]
    assert snapshot(tmp_path) == before  # the earlier result, the scene, nothing beside --out


@pytest.mark.parametrize("row", FILES)
def test_scene_files(row, tmp_path, earlier, capsys):
    refused(FILES[row], tmp_path, earlier, capsys)


@pytest.mark.parametrize("row", GEOMETRY)
def test_geometry(row, tmp_path, earlier, capsys):
    refused(GEOMETRY[row], tmp_path, earlier, capsys)


@pytest.mark.parametrize("row", MATERIALS)
def test_materials(row, tmp_path, earlier, capsys):
    refused(MATERIALS[row], tmp_path, earlier, capsys)


@pytest.mark.parametrize("row", LOADS)
def test_loads_and_conditions(row, tmp_path, earlier, capsys):
    refused(LOADS[row], tmp_path, earlier, capsys)


@pytest.mark.parametrize("row", QUANTITIES)
def test_quantities_and_stops(row, tmp_path, earlier, capsys):
    refused(QUANTITIES[row], tmp_path, earlier, capsys)


@pytest.mark.parametrize("row", SOLVER)
def test_solver_and_petsc(row, tmp_path, earlier, capsys):
    refused(SOLVER[row], tmp_path, earlier, capsys)


@pytest.mark.parametrize("kind", ["pair", "self", "latin1"])
def test_extends_cycles_and_encoding(kind, tmp_path, earlier, capsys):
    from fem.cli import main

    scene = tmp_path / "a.toml"
    if kind == "pair":
        scene.write_text('[scene]\nextends = "b.toml"\nname = "a"\n')
        (tmp_path / "b.toml").write_text('[scene]\nextends = "a.toml"\nname = "b"\n')
        needle = "scene.extends forms a cycle (a.toml -> b.toml -> a.toml)"
    elif kind == "self":
        scene.write_text('[scene]\nextends = "a.toml"\nname = "a"\n')
        needle = "scene.extends forms a cycle (a.toml -> a.toml)"
    else:
        scene.write_bytes(TUBE.read_text().replace("# ", "# \u00e9 ", 1).encode("latin-1"))
        needle = "not UTF-8 text"
    out = tmp_path / "results" / "run"
    shutil.copytree(earlier, out)
    before = snapshot(tmp_path)
    capsys.readouterr()
    code = main(["run", str(scene), "--out", str(out), "--quiet"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines
    assert snapshot(tmp_path) == before


def test_scene_data_of_every_case_loads():
    from fem.scene import scene_from_dict

    cases = ROOT / "cases"
    files = sorted(cases.rglob("*.toml"))
    assert len(files) >= 16
    for p in files:
        scene_from_dict(scene_data(str(p.relative_to(cases).with_suffix(""))))


# ---- as a user types them: a subprocess each -------------------------------------------------
def test_unknown_key_as_a_user(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(GEOMETRY["unknown_key"][0]())
    proc = cli("run", str(scene), "--out", str(tmp_path / "r"))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "scene.geometry.wall_colour" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr and not list(tmp_path.glob("r*"))


def test_bad_petsc_type_as_a_user(tmp_path):
    proc = cli("run", str(TUBE), "--out", str(tmp_path / "r"), "--no-render", "--petsc", "ksp_type=nonsense")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "PETSc refused" in lines[0], proc.stderr
    assert not list(tmp_path.glob("r*"))


def test_missing_scene_file_as_a_user(tmp_path):
    proc = cli("run", str(tmp_path / "nope.toml"))
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and "cannot read" in proc.stderr
