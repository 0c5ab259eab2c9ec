"""The near-nullspace of elasticity for the iterative solvers: the six rigid-body modes of a 3D
displacement space (GAMG coarsens with them; BDDC's face constraints use them), and the field
split of a mixed (u, p) space whose u block carries them (``fem.petsc_options``).
"""

from __future__ import annotations

import numpy as np
from dolfinx import fem
from petsc4py import PETSc


def rigid_body_modes(V: fem.FunctionSpace) -> PETSc.NullSpace:
    """Six rigid-body modes (3 translations, 3 rotations) of a 3D vector space, orthonormalized,
    the near-nullspace GAMG needs to coarsen elasticity well."""
    from contextlib import ExitStack

    from dolfinx import la

    index_map, bs = V.dofmap.index_map, V.dofmap.index_map_bs
    vecs = [la.create_petsc_vector(index_map, bs) for _ in range(6)]
    with ExitStack() as stack:
        basis = [np.asarray(stack.enter_context(v.localForm())) for v in vecs]
        dofs = [V.sub(i).dofmap.list.array for i in range(3)]
        x = V.tabulate_dof_coordinates()[V.dofmap.list.array]
        for i in range(3):
            basis[i][dofs[i]] = 1.0
        basis[3][dofs[0]], basis[3][dofs[1]] = -x[:, 1], x[:, 0]
        basis[4][dofs[0]], basis[4][dofs[2]] = x[:, 2], -x[:, 0]
        basis[5][dofs[2]], basis[5][dofs[1]] = x[:, 1], -x[:, 2]
    la.orthonormalize(vecs)
    return PETSc.NullSpace().create(vectors=vecs, comm=V.mesh.comm)


def field_split(fields: dict[str, np.ndarray], W: fem.FunctionSpace) -> list[tuple[str, PETSc.IS]]:
    """The (name, index set) pairs of PCFieldSplit for a mixed space W whose field 'u' is its
    first sub-space; u's set carries the rigid-body modes as its "nearnullspace", which
    PCFieldSplit attaches to the u block (so GAMG coarsens it as elasticity)."""
    split = []
    for name, dofs in fields.items():
        order = np.argsort(dofs)  # PCFieldSplit wants sorted index sets
        iset = PETSc.IS().createGeneral(dofs[order], comm=W.mesh.comm)
        if name == "u":
            # a node's three components are consecutive in W: block size 3, which GAMG needs to
            # aggregate nodes rather than scalar unknowns (measured on the tube at 96k DOFs:
            # without it 137 s and 4.1 GB for one solve)
            iset.setBlockSize(3)
            iset.compose("nearnullspace", _permuted_modes(W.sub(0).collapse()[0], order))
        split.append((name, iset))
    return split


def _permuted_modes(V: fem.FunctionSpace, order: np.ndarray) -> PETSc.NullSpace:
    """The rigid-body modes of V with their owned entries taken in ``order``: the layout of a
    field's block when its index set is sorted."""
    modes = rigid_body_modes(V)
    vecs = []
    for m in modes.getVecs():
        v = PETSc.Vec().createMPI((len(order), PETSc.DECIDE), comm=V.mesh.comm)
        v.setArray(m.getArray(readonly=True)[: len(order)][order])
        vecs.append(v)
    return PETSc.NullSpace().create(vectors=vecs, comm=V.mesh.comm)
