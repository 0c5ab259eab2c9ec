"""FEBio-style tangent diagnostic: the assembled tangent against finite differences.

For a state u and a random direction d, compare K(u) d with the central difference
[R(u + h d) - R(u - h d)] / (2h).  The error of the central difference is O(h^2), so a
consistent tangent gives a relative error near 1e-7 for h ~ 1e-5 * |u|, an inconsistent
one an O(1) error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI

from scenes import Scene

from .errors import SceneError
from .problem import Mechanics


def tangent_errors(mech: Mechanics, steps: tuple[float, ...] = (1e-6,), seed: int = 0) -> dict[float, float]:
    """The relative error of K d against the central difference of R for each step h, with one
    random direction d: the forms, the tangent and K d are made once for all the steps."""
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

    errors = {}
    for h in steps:
        fd = residual(h)
        fd.axpy(-1.0, residual(-h))
        fd.scale(1.0 / (2 * h))
        fd.axpy(-1.0, Kd)
        errors[h] = fd.norm() / Kd.norm()
    u.x.array[:] = base
    u.x.scatter_forward()
    return errors


def tangent_error(mech: Mechanics, h: float = 1e-6, seed: int = 0) -> float:
    """``tangent_errors`` for one step h."""
    return tangent_errors(mech, (h,), seed)[h]


@dataclass
class TangentCheck:
    """The tangent checked at one state: its load parameter, the residual's norm there, and the
    relative error of K d against the central difference for each step h."""
    state: str
    t: float
    residual_norm_N: float
    errors: dict[float, float]

    def summary(self) -> str:
        errs = ", ".join(f"h={h:.0e}: {e:.3e}" for h, e in self.errors.items())
        return (f"tangent vs central finite difference of the residual at {self.state} (t={self.t:.6g}, "
                f"|R|={self.residual_norm_N:.3e} N): relative error {errs}")


def _residual_norm(mech: Mechanics) -> float:
    b = fpetsc.assemble_vector(fem.form(mech.R))
    b.ghostUpdate(addv=fpetsc.PETSc.InsertMode.ADD, mode=fpetsc.PETSc.ScatterMode.REVERSE)
    fem.set_bc(b, mech.bcs, mech.state.vector, -1.0)  # the Dirichlet rows as Newton sees them
    return float(b.norm())


def tangent_check_scene(scene: Scene | str | Path, fidelity: str | None = None, load: float = 0.5,
                        at: Path | None = None, steps: tuple[float, ...] = (1e-6,),
                        comm: MPI.Comm = MPI.COMM_WORLD) -> TangentCheck:
    """The tangent of a scene against finite differences of its residual, at one of two states:

    * ``at=None``: load parameter ``load`` (a fraction of the path) and a made-up smooth
      finite-strain state (stretch ~10 %, shear, twist), so every term of the form is active;
    * ``at=OUT``: the last converged state of the run on ``--out OUT`` that ``fem run
      --checkpoint`` left in ``OUT.checkpoint`` (an interrupted run), at its own load.  The scene
      and fidelity must be that run's (its identity is checked, as a resume checks it).  This is
      the path's own state: tension-only threads there sit at their kink I4 = 1, which a smooth
      made-up state never reaches, so the error's dependence on h shows where the residual bends.
    """
    from geometry import create_mesh

    from .checkpoint import Checkpoint, checkpoint_folder, put, run_identity
    from .problem import build_mechanics
    from .scene import resolve_run

    scene, fid, fid_name = resolve_run(scene, fidelity)
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.mesh_geometry(fid), fid.mesh_size_mm,
                                     fid.geometry_order, comm, refine=fid.refine, cell=fid.cell)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags)
    if at is not None:
        if mech.mixed:
            raise SceneError("check-tangent --at: the mixed formulation is not checkpointed (displacement only)")
        cp = Checkpoint(checkpoint_folder(at), run_identity(scene, fid_name, fid), mech.V, comm)
        if not cp.exists():
            raise SceneError(f"check-tangent --at: no checkpoint {cp.file} (run `fem run ... --out {at} "
                             "--checkpoint` and interrupt it)")
        meta, vectors, _ = cp.load()
        t = float(meta["path"]["t"])
        mech.set_load(t)
        put(mech.u.vector, vectors["u_n"])
        state = f"{cp.file}, step {len(meta['path']['steps'])}"
    else:
        t = load * scene.t_end
        mech.set_load(t)
        mech.u.interpolate(lambda x: np.stack([0.08 * x[0] + 0.02 * x[1], 0.05 * x[1] - 0.01 * x[2] ** 2 / 10,
                                               0.03 * x[2] + 0.01 * x[0]]))
        if mech.mixed:  # that displacement, and a pressure of 2 % of the first region's bulk modulus
            kappa = next(iter(mech.materials.values())).vol.kappa_MPa
            mech.state.x.array[:] = 0.02 * kappa
            mech.state.x.array[mech.u_map] = mech.u.x.array
            mech.state.x.scatter_forward()
        state = "a made-up smooth state"
    return TangentCheck(state, t, _residual_norm(mech), tangent_errors(mech, steps))
