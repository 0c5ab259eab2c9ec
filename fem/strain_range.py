"""The strain range a run reaches, against the ranges where its laws are Drucker-unstable.

A law may be unstable somewhere in the scanned range (stretch 0.1-10 of the three standard
tests, ``materials.stability``) that a run never approaches: the presets' power laws are
unstable only beyond uniaxial stretch 6, a bending actuator reaches stretch 2.  So the run
tracks, for each region whose law has an unstable range, the largest I1bar - 3 over the
quadrature points of its cells at every converged step, and warns only if that reached the
law's onset (``StabilityReport.onset_I1bar_minus_3``).
"""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from .problem import Mechanics
from .quadrature import points as quadrature_points


class I1barRange:
    """Largest I1bar - 3 = J^(-2/3) tr C - 3 reached so far in each region with an unstable law."""

    def __init__(self, mech: Mechanics, degree: int) -> None:
        self.onset = {name: m.stability.onset_I1bar_minus_3 for name, m in mech.materials.items()
                      if not m.stability.stable}
        self.reached = {name: 0.0 for name in self.onset}
        self.comm = mech.mesh.comm
        self.cells: dict[str, np.ndarray] = {}
        if not self.onset:
            return
        pts = quadrature_points(mech.mesh, degree)
        F = ufl.Identity(3) + ufl.grad(mech.u)
        I1bar = ufl.det(F) ** (-2.0 / 3.0) * ufl.tr(F.T * F)
        self.expr = fem.Expression(I1bar - 3.0, pts)
        n_owned = mech.mesh.topology.index_map(3).size_local
        for name in self.onset:
            cells = mech.cell_tags.find(mech.cell_names[name])
            self.cells[name] = cells[cells < n_owned].astype(np.int32)

    def update(self) -> None:
        for name, cells in self.cells.items():
            local = float(np.max(self.expr.eval(cells))) if cells.size else -math.inf
            self.reached[name] = max(self.reached[name], self.comm.allreduce(local, op=MPI.MAX))

    def warnings(self) -> list[str]:
        return [f"warning: scene.materials.{name}: the run reached I1bar-3 = {self.reached[name]:.3g}, where its law "
                f"is Drucker-unstable (from I1-3 = {self.onset[name]:.3g}); results beyond that are not reliable"
                for name in self.onset if self.reached[name] >= self.onset[name]]

    def record(self, name: str) -> dict[str, float | bool]:
        if name not in self.onset:
            return {}
        return {"onset_I1bar_minus_3": self.onset[name], "max_I1bar_minus_3_reached": self.reached[name],
                "unstable_range_reached": self.reached[name] >= self.onset[name]}
