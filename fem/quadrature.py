"""The quadrature points a mesh's forms use, for pointwise checks that must see the same points
(det F > 0, the strain range of an unstable law, the largest principal strain): basix's rule of
the mesh's own cell (tetrahedron: Xiao-Gimbutas or Keast; hexahedron: Gauss-Jacobi)."""

from __future__ import annotations

from typing import Any

import numpy as np


def cell_type(mesh: Any) -> Any:
    """The basix cell of a dolfinx mesh."""
    import basix

    return getattr(basix.CellType, mesh.topology.cell_type.name)


def points(mesh: Any, degree: int) -> np.ndarray:
    """The reference points of the degree-``degree`` rule on the mesh's cell."""
    import basix

    pts, _ = basix.make_quadrature(cell_type(mesh), degree)
    return pts
