"""Where a Newton solve fails: the part of the model that holds its residual, and the cell a trial
update inverts.

A step that does not converge is reported with (1) the node of the largest residual entry, its
coordinates and region, and the region holding the largest share of ||R||^2 (a localized
failure, such as threads switching between slack and taut in one layer, shows as one region
holding most of it), and (2) the cell where the last halved update had its smallest det F (the
element that the full Newton update would have inverted).  Both are global over the ranks.
"""

from __future__ import annotations

import numpy as np
from dolfinx import fem
from petsc4py import PETSc


class Locator:
    """Region and coordinates of the nodes and cells of a displacement space (not a mixed one)."""

    def __init__(self, V: fem.FunctionSpace, cell_tags, cell_names: dict[str, int]) -> None:
        mesh = V.mesh
        self.comm = mesh.comm
        names = {v: k for k, v in cell_names.items()}
        ncells = mesh.topology.index_map(3).size_local + mesh.topology.index_map(3).num_ghosts
        cell_region = np.full(ncells, -1, dtype=np.int32)
        cell_region[cell_tags.indices] = cell_tags.values
        self.cell_region = cell_region
        self.names = names
        self.bs = V.dofmap.index_map_bs
        self.n_owned = V.dofmap.index_map.size_local
        nodes = V.dofmap.list.array.reshape(ncells, -1)
        self.node_region = np.full(self.n_owned + V.dofmap.index_map.num_ghosts, -1, dtype=np.int32)
        self.node_region[nodes.ravel()] = np.repeat(cell_region, nodes.shape[1])
        self.node_x = dof_coordinates(V)
        geo = mesh.geometry
        self.cell_x = geo.x[geo.dofmap.array.reshape(ncells, -1)].mean(axis=1)

    def _name(self, tag: int) -> str:
        return self.names.get(int(tag), f"cell tag {tag}")

    def residual(self, b: PETSc.Vec) -> str:
        """Where ||R|| sits: the largest entry (node, region) and the region with the largest
        share of ||R||^2."""
        r = b.getArray(readonly=True)[: self.n_owned * self.bs].reshape(-1, self.bs)
        node_sq = (r ** 2).sum(axis=1)
        shares: dict[int, float] = {}
        for tag in np.unique(self.node_region[: self.n_owned]):
            shares[int(tag)] = float(node_sq[self.node_region[: self.n_owned] == tag].sum())
        k = int(np.argmax(node_sq)) if node_sq.size else -1
        mine = (float(np.sqrt(node_sq[k])) if k >= 0 else -1.0,
                tuple(self.node_x[k]) if k >= 0 else (0.0, 0.0, 0.0),
                int(self.node_region[k]) if k >= 0 else -1)
        best = max(self.comm.allgather(mine), key=lambda m: m[0])
        total: dict[int, float] = {}
        for d in self.comm.allgather(shares):
            for tag, v in d.items():
                total[tag] = total.get(tag, 0.0) + v
        whole = sum(total.values()) or 1.0
        top = max(total, key=total.get)
        x = best[1]
        return (f"largest residual {best[0]:.2g} N at ({x[0]:.1f}, {x[1]:.1f}, {x[2]:.1f}) mm in "
                f"'{self._name(best[2])}', {100 * total[top] / whole:.0f} % of |R|^2 in '{self._name(top)}'")

    def cell(self, values: np.ndarray) -> str:
        """The cell of the smallest of ``values`` (one row of quadrature-point values per owned
        cell): its centroid and region."""
        v = values.reshape(values.shape[0], -1).min(axis=1) if values.size else np.array([])
        k = int(np.argmin(v)) if v.size else -1
        mine = (float(v[k]) if k >= 0 else np.inf, tuple(self.cell_x[k]) if k >= 0 else (0.0, 0.0, 0.0),
                int(self.cell_region[k]) if k >= 0 else -1)
        best = min(self.comm.allgather(mine), key=lambda m: m[0])
        x = best[1]
        return f"det F = {best[0]:.2g} at ({x[0]:.1f}, {x[1]:.1f}, {x[2]:.1f}) mm in '{self._name(best[2])}'"



def dof_coordinates(V: fem.FunctionSpace) -> np.ndarray:
    """Where each DOF node of V sits (local nodes, owned then ghosts): its point, for an element
    of point evaluations (Lagrange); else the midpoint of the entity the DOF belongs to (the
    serendipity brick's edge moments: the edge's midpoint).  The latter on straight cells, whose
    geometry nodes are the vertices in basix's numbering (the hexahedra of the structured grids)."""
    try:
        return V.tabulate_dof_coordinates()
    except RuntimeError:  # "this element does not have pointwise evaluation"
        pass
    import basix

    mesh = V.mesh
    ncells = mesh.topology.index_map(3).size_local + mesh.topology.index_map(3).num_ghosts
    nodes = V.dofmap.list.array.reshape(ncells, -1)
    corners = mesh.geometry.x[mesh.geometry.dofmap.array.reshape(ncells, -1)]
    layout = V.dofmap.dof_layout
    topology = basix.topology(getattr(basix.CellType, mesh.topology.cell_type.name))
    x = np.zeros((V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts, 3))
    for dim, entities in enumerate(topology):
        for i, vertices in enumerate(entities):
            local = layout.entity_dofs(dim, i)
            if local:
                x[nodes[:, local]] = corners[:, vertices].mean(axis=1)[:, None, :]
    return x
