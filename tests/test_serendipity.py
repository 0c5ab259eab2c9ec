"""The serendipity brick (``[fidelity] cell = "hexahedron"``, ``element = "serendipity"``): the
20-node element of degree 2 on the structured builders' grid boxes.

* The element: 3 DOFs per vertex and per edge of the grid (no face or cell nodes, so about half of
  Q2's), every quadratic displacement represented exactly (its strain energy on S2 equals Q2's),
  and its edge DOFs placed at the edges' midpoints wherever a DOF needs a position (the locator).
* Its Dirichlet conditions: the edge DOFs are moments, which dolfinx does not set from a
  constant; the zero function in their place must hold the whole trace, not only the vertices.
* The physics on it: the consistent tangent against central differences of the residual, with
  both fiber families, the tension-only SCL and the follower pressure active; 1 and 2 ranks.
* Refused by name where it cannot apply (tetrahedra, another degree, nodal QoIs, line conditions).
"""

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem.diagnostics import tangent_error
from fem.problem import build_mechanics
from geometry import create_mesh

from helpers import variant

SERENDIPITY = {"mesh_size_mm": 4.0, "cell": "hexahedron", "element": "serendipity", "quadrature_degree": 4}


def _mechanics(**fidelity):
    scene = variant("bending/8-10-16_dragon_skin_10_free", **{**SERENDIPITY, **fidelity})
    fid = scene.fidelity(None)
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.geometry, fid.mesh_size_mm, 1, cell=fid.cell,
                                     refine=fid.refine)
    return build_mechanics(scene, fid, mesh, ct, ft, tags)


def _global(mesh, dim):
    mesh.topology.create_entities(dim)
    return mesh.topology.index_map(dim).size_global


def test_twenty_nodes_per_brick_and_quadratics_exact():
    mech = _mechanics()
    mesh = mech.mesh
    V = mech.V
    assert mech.element == "S2" and V.dofmap.dof_layout.num_dofs == 20
    dofs = V.dofmap.index_map.size_global * V.dofmap.index_map_bs
    assert dofs == 3 * (_global(mesh, 0) + _global(mesh, 1))
    Q = fem.VectorFunctionSpace(mesh, ("CG", 2))
    assert dofs < 0.6 * Q.dofmap.index_map.size_global * 3  # the 27-node brick's
    # a quadratic displacement: both spaces hold it, so its energy integral is the same to rounding
    quadratic = lambda x: np.stack([1e-2 * x[0] * x[1], 2e-3 * x[2] ** 2 - 1e-3 * x[0] * x[2], 3e-3 * x[1] ** 2])  # noqa: E731
    energy = []
    for space in (V, Q):
        w = fem.Function(space)
        w.interpolate(quadratic)
        E = ufl.sym(ufl.grad(w))
        form = fem.form(ufl.inner(E, E) * ufl.dx(domain=mesh, metadata={"quadrature_degree": 4}))
        energy.append(mesh.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))
    assert energy[0] > 0.0
    assert energy[0] == pytest.approx(energy[1], rel=1e-12)


def test_edge_moments_sit_at_the_edge_midpoints():
    """The locator (and the checkpoint, the mode files) place each DOF: a vertex's at the vertex, an
    edge moment's at the edge's midpoint, so every position is distinct and on the grid."""
    from fem.locate import dof_coordinates

    mech = _mechanics()
    mesh = mech.mesh
    x = dof_coordinates(mech.V)
    mesh.topology.create_entities(1)
    n_vertices = mesh.topology.index_map(0).size_local + mesh.topology.index_map(0).num_ghosts
    n_edges = mesh.topology.index_map(1).size_local + mesh.topology.index_map(1).num_ghosts
    assert len(x) == n_vertices + n_edges
    assert len(np.unique(np.round(x, 9), axis=0)) == len(x)
    # the midpoints of the mesh's edges, from their vertex coordinates
    from dolfinx.mesh import compute_midpoints

    mid = compute_midpoints(mesh, 1, np.arange(n_edges, dtype=np.int32))
    known = {tuple(p) for p in np.round(np.vstack([mesh.geometry.x, mid]), 9)}
    assert all(tuple(p) in known for p in np.round(x, 9))


def test_zero_conditions_hold_the_whole_trace():
    """A random state with the clamp (x, y, z) and the symmetry plane (z) applied: u vanishes on
    the clamped face, u_z on the symmetry plane, as integrals of the trace (edge midpoints
    included), while the components left free there do not."""
    mech = _mechanics()
    rng = np.random.default_rng(3)
    mech.u.x.array[:] = rng.standard_normal(mech.u.x.array.size)
    fem.set_bc(mech.u.vector, mech.bcs)
    mech.u.x.scatter_forward()
    comm = mech.mesh.comm

    def trace(expr, surface):
        form = fem.form(expr * mech.ds(mech.facet_names[surface]))
        return comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)

    u = mech.u
    assert trace(ufl.inner(u, u), "base") == pytest.approx(0.0, abs=1e-24)
    assert trace(u[2] ** 2, "sym") == pytest.approx(0.0, abs=1e-24)
    assert trace(u[0] ** 2, "sym") > 1.0  # x and y are free on the plane


def test_tangent_matches_finite_differences_on_serendipity_bricks():
    mech = _mechanics()
    mech.set_load(0.1)  # 38 kPa of follower pressure
    # a smooth bending-like state: the SCL threads in tension on one side, slack on the other
    mech.u.interpolate(lambda x: np.stack([-2e-3 * x[0] * (x[1] - 4.0), 1e-3 * x[0] ** 2 / 20.0, 1e-3 * x[2]]))
    # h = 1e-7: at 1e-6 the perturbation still moves some of the SCL's quadrature points across the
    # threads' kink at I4 = 1 (measured: 5.9e-5 and 2.1e-5 for two directions, 1e-10 at 1e-7; Q2 on
    # the same state: 6e-11 at 1e-6, the kink crossed only from 1e-5)
    err = tangent_error(mech, h=1e-7)
    assert err < 1e-8, err


@pytest.mark.parametrize("fidelity, match", [
    ('cell = "tetrahedron"\nelement = "serendipity"', r"fidelity\.fast\.element.*give cell = 'hexahedron'"),
    ('cell = "hexahedron"\ngeometry_order = 1\nelement = "serendipity"\ndegree = 1',
     r"fidelity\.fast\.degree.*20-node brick"),
    ('cell = "hexahedron"\ngeometry_order = 1\nelement = "nurbs"', r"fidelity\.fast\.element.*'nurbs' must be"),
])
def test_bad_serendipity_fidelity_is_one_line_naming_the_field(tmp_path, fidelity, match):
    from fem.scene import load_scene
    from scenes import SceneError

    from conftest import ROOT

    scene = tmp_path / "s.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_free.toml"}"\n'
                     f'[fidelity.fast]\n{fidelity}\n')
    with pytest.raises(SceneError, match=match):
        load_scene(scene)


def test_serendipity_with_what_reads_nodes_is_refused_by_name(tmp_path):
    """The block scene reads its deflection curve at the nodes of a line (and pins its plate line by
    coordinates); BDDC builds its corners from nodal coordinates.  Both are refused for the fidelity
    a run takes, before meshing, and a scene may keep a serendipity preset beside the Lagrange one
    it runs."""
    from fem.scene import load_scene, resolve_run
    from scenes import SceneError

    from conftest import ROOT

    scene = tmp_path / "s.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_block.toml"}"\n'
                     '[fidelity.fast]\ncell = "hexahedron"\ngeometry_order = 1\nelement = "serendipity"\n')
    load_scene(scene)  # the preset alone is not an error
    with pytest.raises(SceneError, match=r"fidelity\.fast\.element: 'serendipity' with scene\.qoi\[2\]\.kind"):
        resolve_run(scene, "fast")
    resolve_run(scene, "fast_tet")
    free = tmp_path / "f.toml"
    free.write_text(f'[scene]\nextends = "{ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_free.toml"}"\n'
                    '[solver]\nlinear = "bddc"\n')
    with pytest.raises(SceneError, match=r"fidelity\.fast\.element: 'serendipity' with scene\.solver\.linear"):
        resolve_run(free)
    resolve_run(free, "fast_tet")


@pytest.mark.mpi
def test_serendipity_one_and_two_ranks_agree(tmp_path):
    """The short segment on serendipity bricks on 1 and 2 ranks: the same tip angle."""
    import json

    from conftest import ROOT, cli

    scene = tmp_path / "s2.toml"
    scene.write_text(f'[scene]\nextends = "{ROOT / "cases" / "bending" / "8-10-16_dragon_skin_10_free.toml"}"\n'
                     'name = "short_s2"\nfidelity = "fast"\n\n[geometry]\nlength_mm = 10.0\n\n'
                     '[fidelity.fast]\ncell = "hexahedron"\nelement = "serendipity"\nquadrature_degree = 4\n'
                     'dt_initial = 0.5\ndt_max = 0.5\n\n'
                     '[[pressure]]\nsurfaces = ["cavity"]\nunit = "kPa"\npath = [[0.0, 0.0], [1.0, 10.0]]\n')
    angle = {}
    for ranks in (1, 2):
        out = tmp_path / f"np{ranks}"
        proc = cli("run", str(scene), "--out", str(out), "--no-render", "--quiet", ranks=ranks)
        assert proc.returncode == 0, proc.stderr
        side = json.loads((out / "sidecar.json").read_text())
        assert side["ranks"] == ranks and side["mesh"]["element"] == "S2"
        assert (out / "fields.xdmf").is_file()
        angle[ranks] = json.loads((out / "history.json").read_text())["steps"][-1]["tip_angle_deg"]
    assert angle[1] > 1.0
    assert angle[2] == pytest.approx(angle[1], rel=1e-6)
