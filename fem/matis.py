"""A tangent as PETSc's unassembled MATIS, for BDDC (``fem.linear_probe --solver bddc``).

BDDC (balancing domain decomposition by constraints, ``-pc_type bddc``) needs each rank's
*subdomain* matrix, not the assembled rows: K = sum_s R_s^T K_s R_s, with K_s the Neumann
matrix of the cells the rank owns.  dolfinx 0.5 assembles through ``MatSetValuesLocal`` in its
local dof numbering (owned dofs, then ghosts), which a MATIS with that numbering as its
local-to-global map takes as it is.  Two things differ from the assembled matrix:

- Ghost cells (the mesh is ghosted by shared facet) bring dofs that no owned cell touches.
  Their local rows stay empty, and an empty row makes K_s singular, so the subdomain is
  restricted to the dofs its owned cells touch.
- A Dirichlet dof's row and column are zeroed in every subdomain's cell matrices, and dolfinx
  puts the unit diagonal only on the rank that owns the dof.  Each of the m subdomains that
  hold the dof gets 1/m instead, so that K_s is non-singular and the sum is still 1.  (The
  right-hand side of a Newton increment is zero there, so the split does not change it.)

``tests/test_scaling.py`` checks K x on the MATIS against the assembled matrix on 2 ranks.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from dolfinx import fem, la
from dolfinx.fem import petsc as fpetsc
from petsc4py import PETSc


def _owned_cell_dofs(V: fem.FunctionSpace) -> np.ndarray:
    """The local (owned + ghost numbering) block dofs of each cell this rank owns, one row per cell."""
    ncells = V.mesh.topology.index_map(V.mesh.topology.dim).size_local
    return V.dofmap.list.array.reshape(-1, V.dofmap.dof_layout.num_dofs)[:ncells].astype(np.int64)


def _local_pattern(cell_dofs: np.ndarray, nl: int) -> tuple[np.ndarray, np.ndarray]:
    """The block CSR pattern (indptr, indices) of the owned cells' matrices on nl local block dofs."""
    k = cell_dofs.shape[1]
    key = np.unique(np.repeat(cell_dofs, k, axis=1).ravel() * nl + np.tile(cell_dofs, (1, k)).ravel())
    rows, cols = key // nl, key % nl
    indptr = np.zeros(nl + 1, dtype=PETSc.IntType)
    np.add.at(indptr, rows + 1, 1)
    return np.cumsum(indptr).astype(PETSc.IntType), cols.astype(PETSc.IntType)


def assemble_matis(a: fem.FormMetaClass, V: fem.FunctionSpace, bcs: list) -> PETSc.Mat:
    """The bilinear form ``a`` on V x V as a MATIS (module docstring): one subdomain per rank,
    the dofs its owned cells touch, the Dirichlet diagonal split over the subdomains."""
    comm = V.mesh.comm
    im, bs = V.dofmap.index_map, V.dofmap.index_map_bs
    nl = im.size_local + im.num_ghosts
    n, N = im.size_local * bs, im.size_global * bs
    gidx = im.local_to_global(np.arange(nl, dtype=np.int32)).astype(PETSc.IntType)
    # 1. Assemble in dolfinx's local numbering.
    lg_all = PETSc.LGMap().create(gidx, bsize=bs, comm=comm)
    A_all = PETSc.Mat().createIS([(n, N), (n, N)], lgmapr=lg_all, lgmapc=lg_all, comm=comm)
    cell_dofs = _owned_cell_dofs(V)
    indptr, indices = _local_pattern(cell_dofs, nl)
    loc = PETSc.Mat().createBAIJ(size=(nl * bs, nl * bs), bsize=bs, csr=(indptr, indices), comm=PETSc.COMM_SELF)
    loc.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
    A_all.setISLocalMat(loc)
    fpetsc.assemble_matrix(A_all, a, bcs)
    A_all.assemble()
    # 2. Restrict each subdomain to the dofs its owned cells touch.
    touched = np.zeros(nl, dtype=bool)  # the local block dofs an owned cell touches
    touched[cell_dofs.ravel()] = True
    count = la.vector(im, 1)
    count.array[:] = touched
    count.scatter_reverse(la.ScatterMode.add)
    count.scatter_forward()
    multiplicity = count.array.copy()  # subdomains holding each local dof
    keep = np.flatnonzero(touched).astype(PETSc.IntType)
    lg = PETSc.LGMap().create(gidx[keep], bsize=bs, comm=comm)
    A = PETSc.Mat().createIS([(n, N), (n, N)], lgmapr=lg, lgmapc=lg, comm=comm)
    full = A_all.getISLocalMat()
    block_is = PETSc.IS().createBlock(bs, keep, comm=PETSc.COMM_SELF)
    sub = full.createSubMatrix(block_is, block_is)
    A_all.restoreISLocalMat(full)
    A_all.destroy()
    # 3. The Dirichlet diagonal: 1/m on each of the m subdomains holding the dof.
    new = -np.ones(nl, dtype=np.int64)
    new[keep] = np.arange(keep.size)
    for bc in bcs:
        dofs = bc.dof_indices()[0]  # unrolled local indices of V
        blocks = dofs // bs
        held = touched[blocks]
        for dof, block in zip(dofs[held], blocks[held]):
            row = int(new[block] * bs + dof % bs)
            sub.setValue(row, row, 1.0 / multiplicity[block], addv=PETSc.InsertMode.INSERT_VALUES)
    sub.assemble()
    # MUMPS factors the subdomain solves; it takes AIJ here (BAIJ failed in MatMatSolve, measured).
    A.setISLocalMat(sub.convert("seqaij"))
    A.assemble()
    return A


def dof_coordinates(V: fem.FunctionSpace) -> np.ndarray:
    """The coordinates of every owned scalar dof (each node once per component), which BDDC's
    corner selection needs (``PCSetCoordinates``)."""
    owned = V.tabulate_dof_coordinates()[: V.dofmap.index_map.size_local]
    return np.repeat(owned, V.dofmap.index_map_bs, axis=0)


def bddc_options() -> dict[str, Any]:
    """BDDC as measured on the actuator and the tube (docs/cluster.md, "BDDC"):

    - FGMRES: with GMRES the true residual stayed at 0.08-0.18 while GMRES reported convergence
      (tube, 2 ranks), so the preconditioner is not a fixed linear operator here;
    - corner selection from the dof coordinates, and face constraints: without them the floating
      subdomains' Neumann problems were singular (no primal vertex was found on 4 ranks);
    - MUMPS for the subdomain solves (PETSc's own LU broke down in MatMatSolve), not symmetric
      (the follower pressure's load stiffness);
    - deluxe scaling, the interface averaged by the neighbours' Schur complements instead of by
      the multiplicity: the actuator at 4 mm took 22 / 36 / 54 iterations on 2 / 4 / 8
      subdomains against 41 / 60 / 162 or none.  PETSc factors those Schur complements as
      symmetric positive definite unless told otherwise (``sub_schurs_*``): on this tangent that
      Cholesky hit a zero pivot, so they are factored by LU."""
    return {"ksp_type": "fgmres", "ksp_gmres_restart": 300, "ksp_pc_side": "right",
            "ksp_norm_type": "unpreconditioned", "ksp_rtol": 1e-8, "ksp_max_it": 300, "pc_type": "bddc",
            "pc_bddc_symmetric": 0, "pc_bddc_corner_selection": 1, "pc_bddc_use_faces": 1,
            "pc_bddc_dirichlet_pc_factor_mat_solver_type": "mumps",
            "pc_bddc_neumann_pc_factor_mat_solver_type": "mumps",
            "pc_bddc_use_deluxe_scaling": 1, "sub_schurs_symmetric": 0, "sub_schurs_hermitian": 0,
            "sub_schurs_posdef": 0}
