"""Hexahedral cells (``[fidelity] cell = "hexahedron"``): the structured builders' grid boxes
meshed as themselves, degree 2 the 27-node Lagrange Q2.

* The mesh: one hexahedron per grid box (the tetrahedral mesh has six), every region's volume
  and the channel's volume exact (boxes), the same named surfaces.
* The physics on it: the consistent tangent against central differences of the residual on the
  actuator with both fiber families, the tension-only SCL and the follower pressure active; a
  short actuator segment converging toward the tetrahedral P2 answer under nested refinement.
* Refused by name where it cannot apply (an unstructured builder, a curved geometry order).
"""

import os

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem.diagnostics import tangent_error
from fem.problem import build_mechanics
from geometry import GeometryError, create_mesh

from helpers import run, variant

DIMS = {"length_mm": 20.0, "cap_mm": 4.0, "fiber_layer_mm": 0.5, "half": True}


def _count(mesh):
    return MPI.COMM_WORLD.allreduce(mesh.topology.index_map(3).size_local)


def test_one_hexahedron_per_grid_box_with_exact_volumes():
    tet = create_mesh("actuator", DIMS, 4.0, 1)
    hexa = create_mesh("actuator", DIMS, 4.0, 1, cell="hexahedron")
    assert hexa[0].topology.cell_type.name == "hexahedron"
    assert 6 * _count(hexa[0]) == _count(tet[0]) == tet[3].cells_expected
    assert set(hexa[3].facets) == set(tet[3].facets)
    volumes = {}
    for mesh, ct, _, tags in (tet, hexa):
        dx = ufl.Measure("dx", domain=mesh, subdomain_data=ct)
        volumes[mesh.topology.cell_type.name] = [
            MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(1.0 * dx(tags.cells[n])))) for n in tags.cells]
    # the fiber layer of the half model: half of the square ring 10 - 9 mm over the 20 mm segment
    assert volumes["hexahedron"][list(hexa[3].cells).index("fiber")] == pytest.approx(
        0.5 * (10.0 ** 2 - 9.0 ** 2) * 20.0, rel=1e-12)
    np.testing.assert_allclose(volumes["hexahedron"], volumes["tetrahedron"], rtol=1e-12)


def test_the_cavity_volume_on_hexahedra_is_the_channel():
    """The cavity's volume from its boundary (the quadrilateral facets' normals and areas): the
    8 x 8 mm channel over the 60 mm bending segment, 3840 mm^3 (the scene doubles the half)."""
    from fem.qoi import build_qois

    scene = variant("bending/8-10-16_dragon_skin_10_free", mesh_size_mm=4.0, cell="hexahedron",
                    element="lagrange", quadrature_degree=4)
    fid = scene.fidelity(None)
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.geometry, fid.mesh_size_mm, 1, cell=fid.cell)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags)
    q = build_qois(mech)
    assert q["cavity_volume_mm3"]() == pytest.approx(8.0 * 8.0 * 60.0, rel=1e-12)


def test_tangent_matches_finite_differences_on_q2_hexahedra():
    scene = variant("bending/8-10-16_dragon_skin_10_free", mesh_size_mm=4.0, cell="hexahedron",
                    element="lagrange", quadrature_degree=4)
    fid = scene.fidelity(None)
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.geometry, fid.mesh_size_mm, 1, cell=fid.cell)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags)
    mech.set_load(0.1)  # 38 kPa of follower pressure
    # a smooth bending-like state: the SCL threads in tension on one side, slack on the other
    mech.u.interpolate(lambda x: np.stack([-2e-3 * x[0] * (x[1] - 4.0), 1e-3 * x[0] ** 2 / 20.0, 1e-3 * x[2]]))
    err = tangent_error(mech, h=1e-6)
    assert err < 1e-6, err


def test_hexahedra_on_an_unstructured_builder_are_refused_by_name():
    with pytest.raises(GeometryError, match="fidelity.cell = 'hexahedron'"):
        create_mesh("tube", {"inner_radius_mm": 2.0, "outer_radius_mm": 4.0, "height_mm": 4.0}, 2.0, 1,
                    cell="hexahedron")


def test_a_hexahedron_scene_on_the_tube_is_one_line_naming_the_field(tmp_path):
    from fem.scene import load_scene
    from scenes import SceneError

    from conftest import ROOT

    scene = tmp_path / "s.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\n'
                     '[fidelity.fast]\nmesh_size_mm = 2.0\ncell = "hexahedron"\ngeometry_order = 1\n')
    with pytest.raises(SceneError, match=r"fidelity\.fast\.cell.*not a grid of boxes"):
        load_scene(scene)
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "tube_neohooke.toml"}"\n'
                     '[fidelity.fast]\nmesh_size_mm = 2.0\ncell = "prism"\n')
    with pytest.raises(SceneError, match=r"fidelity\.fast\.cell.*'prism' must be"):
        load_scene(scene)


def _short(refine, cell):
    """The order study's 10 mm segment (docs/fidelity.md) to 10 kPa in one step, at refine r, on
    the uniform grid it was measured on (without the presets' graded zones)."""
    def edit(d):
        d["geometry"]["length_mm"] = 10.0
        d["pressure"][0]["path"] = [[0.0, 0.0], [1.0, 10.0]]
        d["stop"] = []
    return variant("bending/8-10-16_dragon_skin_10_free", edit=edit, mesh_size_mm=4.0, refine=refine, cell=cell,
                   element="lagrange", quadrature_degree=4, dt_initial=1.0, dt_max=1.0, mesh={})


@pytest.mark.mpi
def test_q2_hexahedra_one_and_two_ranks_agree(tmp_path):
    """The short segment on Q2 hexahedra on 1 and 2 ranks: the same tip angle."""
    import json

    from conftest import ROOT, cli

    scene = tmp_path / "hex.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_free.toml"}"\n'
                     'name = "short_hex"\nfidelity = "fast"\n\n[geometry]\nlength_mm = 10.0\n\n'
                     '[fidelity.fast]\ncell = "hexahedron"\nelement = "lagrange"\nquadrature_degree = 4\n'
                     'dt_initial = 0.5\ndt_max = 0.5\n\n'
                     '[[pressure]]\nsurfaces = ["cavity"]\nunit = "kPa"\npath = [[0.0, 0.0], [1.0, 10.0]]\n')
    angle = {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", str(scene), "--out", str(out), "--no-render", "--no-fields", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        side = json.loads((out / "sidecar.json").read_text())
        assert side["ranks"] == ranks and side["fidelity"]["cell"] == "hexahedron" and side["mesh"]["element"] == "Q2"
        angle[ranks] = json.loads((out / "history.json").read_text())["steps"][-1]["tip_angle_deg"]
    assert angle[1] > 1.0
    assert angle[2] == pytest.approx(angle[1], rel=1e-6)


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("SPA_ALL_CASES") != "1", reason="about 4 min: make test-cases (SPA_ALL_CASES=1)")
def test_q2_hexahedra_and_p2_tetrahedra_converge_toward_each_other(tmp_path):
    """Two discretizations of one problem: under nested refinement (refine 1 -> 2, thin layers
    included) the gap between their tip angles must shrink, by at least the factor 2^0.9 that an
    order-1.1 convergence (both's, measured by make pareto) leaves after safety.  Measured at
    10 kPa: gap 0.033 deg at refine 1 (tet 1.3265, hex 1.3595), 0.0118 deg at refine 2 (1.5467,
    1.5585), 2.8x smaller; the three-level study to 40 kPa: docs/fidelity.md, "Q2 hexahedra"."""
    angles = {}
    for cell in ("tetrahedron", "hexahedron"):
        for r in (1, 2):
            s = run(_short(r, cell), tmp_path, f"{cell}{r}")
            assert s.status == "completed", s.message
            angles[cell, r] = s.steps[-1]["tip_angle_deg"]
    gap = [abs(angles["hexahedron", r] - angles["tetrahedron", r]) for r in (1, 2)]
    print(angles, gap)
    assert gap[1] < gap[0] / 2 ** 0.9
