"""fem.locate: a failed solve says where its residual sits and which cell its update inverted.

A residual put on the nodes of one region only must be reported 100 % there, with its largest
entry at the node that carries it; the smallest det F of a field of values at the cell that
holds it."""

import numpy as np
from dolfinx import fem, mesh
from mpi4py import MPI

from fem.locate import Locator


def _two_regions():
    m = mesh.create_unit_cube(MPI.COMM_WORLD, 4, 4, 4)
    V = fem.VectorFunctionSpace(m, ("Lagrange", 2))
    tdim = m.topology.dim
    ncells = m.topology.index_map(tdim).size_local + m.topology.index_map(tdim).num_ghosts
    cells = np.arange(ncells, dtype=np.int32)
    mid = mesh.compute_midpoints(m, tdim, cells)
    tags = mesh.meshtags(m, tdim, cells, np.where(mid[:, 0] < 0.5, 1, 2).astype(np.int32))
    return m, V, tags, Locator(V, tags, {"left": 1, "right": 2})


def test_residual_located_in_its_region():
    m, V, tags, loc = _two_regions()
    u = fem.Function(V)
    x = V.tabulate_dof_coordinates()
    # R = x - 0.5 on the nodes with x > 0.75 (inside 'right' only), largest at x = 1, y = z = 1
    n_owned = V.dofmap.index_map.size_local
    r = u.x.array.reshape(-1, 3)
    hot = x[:, 0] > 0.75
    r[hot, 0] = x[hot, 0] - 0.5 + 0.1 * x[hot, 1] + 0.01 * x[hot, 2]
    assert np.count_nonzero(hot[:n_owned]) or MPI.COMM_WORLD.size > 1
    said = loc.residual(u.vector)
    assert "100 % of |R|^2 in 'right'" in said, said
    assert "at (1.0, 1.0, 1.0) mm in 'right'" in said, said


def test_smallest_det_f_located_at_its_cell():
    m, V, tags, loc = _two_regions()
    ncells = m.topology.index_map(3).size_local
    mid = mesh.compute_midpoints(m, 3, np.arange(ncells, dtype=np.int32))
    # det F = 0.5 + distance from (0.1, 0.1, 0.1): smallest in the left corner cell
    d = 0.5 + np.linalg.norm(mid - 0.1, axis=1)
    values = np.repeat(d[:, None], 4, axis=1)
    k = int(np.argmin(d))
    value, at = min(MPI.COMM_WORLD.allgather((float(d[k]), tuple(mid[k]))))
    said = loc.cell(values)
    assert said == f"det F = {value:.2g} at ({at[0]:.1f}, {at[1]:.1f}, {at[2]:.1f}) mm in 'left'", said
