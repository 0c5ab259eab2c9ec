"""A tangent as PETSc's unassembled MATIS, for BDDC (``[solver] linear = "bddc"``, ``fem.linear_probe --solver bddc``).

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


class SubdomainTangent:
    """The bilinear form ``a`` on V x V as a MATIS (module docstring), assembled again into the
    same matrix at every call: one subdomain per rank, the dofs its owned cells touch, the
    Dirichlet diagonal split over the subdomains.  What does not change between Newton
    iterations (the patterns, the local-to-global maps, the restriction, the Dirichlet rows) is
    built once; each ``assemble`` is dolfinx's assembly, one sub-matrix extraction and one
    conversion into the subdomain matrix, reused in place."""

    def __init__(self, a: fem.FormMetaClass, V: fem.FunctionSpace, bcs: list) -> None:
        comm = V.mesh.comm
        self.a, self.bcs = a, bcs
        im, bs = V.dofmap.index_map, V.dofmap.index_map_bs
        nl = im.size_local + im.num_ghosts
        n, N = im.size_local * bs, im.size_global * bs
        gidx = im.local_to_global(np.arange(nl, dtype=np.int32)).astype(PETSc.IntType)
        # dolfinx assembles in its own local numbering (owned, then ghosts): a MATIS on that map
        lg_all = PETSc.LGMap().create(gidx, bsize=bs, comm=comm)
        self._all = PETSc.Mat().createIS([(n, N), (n, N)], lgmapr=lg_all, lgmapc=lg_all, comm=comm)
        cell_dofs = _owned_cell_dofs(V)
        indptr, indices = _local_pattern(cell_dofs, nl)
        loc = PETSc.Mat().createBAIJ(size=(nl * bs, nl * bs), bsize=bs, csr=(indptr, indices), comm=PETSc.COMM_SELF)
        loc.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        self._all.setISLocalMat(loc)
        # the subdomain: the local block dofs an owned cell touches, and how many subdomains hold each
        touched = np.zeros(nl, dtype=bool)
        touched[cell_dofs.ravel()] = True
        count = la.vector(im, 1)
        count.array[:] = touched
        count.scatter_reverse(la.ScatterMode.add)
        count.scatter_forward()
        multiplicity = count.array.copy()
        keep = np.flatnonzero(touched).astype(PETSc.IntType)
        # the subdomain's interface: its block dofs that another subdomain holds too (in the kept numbering)
        self.interface_blocks = np.flatnonzero(multiplicity[keep] > 1.5).astype(PETSc.IntType)
        self.block_size = bs
        self._keep = PETSc.IS().createBlock(bs, keep, comm=PETSc.COMM_SELF)
        lg = PETSc.LGMap().create(gidx[keep], bsize=bs, comm=comm)
        self.matrix = PETSc.Mat().createIS([(n, N), (n, N)], lgmapr=lg, lgmapc=lg, comm=comm)
        # the Dirichlet rows of the subdomain and their share 1/m of the unit diagonal
        new = -np.ones(nl, dtype=np.int64)
        new[keep] = np.arange(keep.size)
        rows, share = [], []
        for bc in bcs:
            dofs = bc.dof_indices()[0]  # unrolled local indices of V
            blocks = dofs // bs
            held = touched[blocks]
            rows.extend(new[blocks[held]] * bs + dofs[held] % bs)
            share.extend(1.0 / multiplicity[blocks[held]])
        self._rows = np.asarray(rows, dtype=PETSc.IntType)
        self._share = np.asarray(share, dtype=PETSc.ScalarType)
        # the owned dofs' coordinates, for BDDC's corner selection (``PCSetCoordinates``)
        self.coordinates = dof_coordinates(V)
        self._sub: PETSc.Mat | None = None
        self._aij: PETSc.Mat | None = None

    def assemble(self) -> PETSc.Mat:
        """Assemble ``a`` at the current coefficients into ``self.matrix`` (returned)."""
        self._all.zeroEntries()
        fpetsc.assemble_matrix(self._all, self.a, self.bcs)
        self._all.assemble()
        full = self._all.getISLocalMat()
        # a fresh extraction: MatCreateSubMatrix_SeqBAIJ refuses to reuse its result ("Submatrix
        # wrong size", PETSc 3.18)
        if self._sub is not None:
            self._sub.destroy()
        self._sub = full.createSubMatrix(self._keep, self._keep)
        self._all.restoreISLocalMat(full)
        for row, value in zip(self._rows, self._share):  # 1/m on each of the m subdomains
            self._sub.setValue(int(row), int(row), float(value), addv=PETSc.InsertMode.INSERT_VALUES)
        self._sub.assemble()
        # MUMPS factors the subdomain solves; it takes AIJ here (BAIJ failed in MatMatSolve, measured).
        aij = self._sub.convert("seqaij")
        if self._aij is None:
            self._aij = aij
            self.matrix.setISLocalMat(aij)
        else:
            # the values into the subdomain matrix BDDC already holds
            local = self.matrix.getISLocalMat()
            aij.copy(local, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            self.matrix.restoreISLocalMat(local)
            aij.destroy()
        self.matrix.assemble()
        return self.matrix


def dof_coordinates(V: fem.FunctionSpace) -> np.ndarray:
    """The coordinates of every owned scalar dof (each node once per component), which BDDC's
    corner selection needs (``PCSetCoordinates``)."""
    owned = V.tabulate_dof_coordinates()[: V.dofmap.index_map.size_local]
    return np.repeat(owned, V.dofmap.index_map_bs, axis=0)
