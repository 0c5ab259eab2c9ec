"""FEBio-style tangent diagnostic: the assembled tangent against finite differences.

For a state u and a random direction d, compare K(u) d with the central difference
[R(u + h d) - R(u - h d)] / (2h).  The error of the central difference is O(h^2), so a
consistent tangent gives a relative error near 1e-7 for h ~ 1e-5 * |u|, an inconsistent
one an O(1) error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc

from .problem import Mechanics


def tangent_error(mech: Mechanics, h: float = 1e-6, seed: int = 0) -> float:
    R, K = fem.form(mech.R), fem.form(mech.dR)
    u = mech.state  # the Newton unknown: u, or (u, p) in the mixed formulation
    rng = np.random.default_rng(seed + mech.mesh.comm.rank)
    d = fem.Function(u.function_space)
    d.x.array[:] = rng.standard_normal(d.x.array.shape)
    d.x.scatter_forward()
    A = fpetsc.assemble_matrix(K)
    A.assemble()
    Kd = A.createVecLeft()
    A.mult(d.vector, Kd)
    base = u.x.array.copy()

    def residual(shift: float):
        u.x.array[:] = base + shift * d.x.array
        u.x.scatter_forward()
        b = fpetsc.assemble_vector(R)
        b.ghostUpdate(addv=fpetsc.PETSc.InsertMode.ADD, mode=fpetsc.PETSc.ScatterMode.REVERSE)
        return b

    fd = residual(h)
    fd.axpy(-1.0, residual(-h))
    fd.scale(1.0 / (2 * h))
    u.x.array[:] = base
    u.x.scatter_forward()
    diff = fd.copy()
    diff.axpy(-1.0, Kd)
    return diff.norm() / Kd.norm()


def tangent_check_scene(scene_path: Path, fidelity: str | None, load: float) -> float:
    """Tangent error of a scene at load parameter ``load`` and a random smooth state."""
    from geometry import create_mesh

    from .problem import build_mechanics
    from .scene import load_scene

    scene = load_scene(scene_path)
    fid = scene.fidelity(fidelity)
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.mesh_geometry(fid), fid.mesh_size_mm,
                                     fid.geometry_order, refine=fid.refine, cell=fid.cell)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags)
    mech.set_load(load * scene.t_end)
    # A smooth finite-strain state (stretch ~10 %, shear, twist) so every term is active.
    mech.u.interpolate(lambda x: np.stack([0.08 * x[0] + 0.02 * x[1], 0.05 * x[1] - 0.01 * x[2] ** 2 / 10,
                                           0.03 * x[2] + 0.01 * x[0]]))
    if mech.mixed:  # that displacement, and a pressure of 2 % of the first region's bulk modulus
        kappa = next(iter(mech.materials.values())).vol.kappa_MPa
        mech.state.x.array[:] = 0.02 * kappa
        mech.state.x.array[mech.u_map] = mech.u.x.array
        mech.state.x.scatter_forward()
    return tangent_error(mech)
