"""Stability along a load path: the tangent's eigenvalues nearest zero at each converged state.

An equilibrium u(t) of R(u; t) = 0 is stable while the tangent K = dR/du is positive definite
on the admissible displacements (for conservative loads K is the second variation of the
potential).  Where the lowest eigenvalue crosses zero the path meets a critical point; with
phi the critical mode and f = dR/dt the load vector (finite-differenced in t):
  - a limit point if phi . f != 0: the load passes an extremum along the path;
  - a bifurcation point if phi . f = 0: another branch crosses (Euler buckling of a column,
    lateral buckling), and load stepping walks on along the now unstable branch.
The eigenproblem is K phi = omega M phi with M the L2 Gram matrix of the displacement space
(M_ij = int N_i . N_j dX, unit density), so omega is a Rayleigh quotient
int grad(phi) : A : grad(phi) dX / int |phi|^2 dX in MPa/mm^2, independent of the mesh as it is
refined.  Dirichlet rows carry K_ii = 1 and M_ii = 0: their eigenvalues are infinite and never
found.  SLEPc solves it by shift-and-invert about sigma = 0 with MUMPS LU (one extra
factorization per step), the eigenvalues nearest zero first; K is not symmetric under
follower pressure, so the problem is taken as non-Hermitian and omega's real part is used.

The eigenvalues nearest zero miss a crossing on a model with a soft part: on the cuff wrapped on
the leg the tissue's modes sit at 2e-5 MPa/mm^2 while a mode of the 1 mm silicone layer falls
from O(0.1) through zero between two steps, and is never the one nearest zero.  The monitor
therefore also counts the tangent's negative eigenvalues at every step, by Sylvester's law of
inertia: the number of negative pivots of an LDL^T factorization (MUMPS Cholesky, ICNTL(13) = 1
so that the count is global in parallel) of the symmetric part K_s = (K + K^T) / 2.  K_s and the
pencil (K_s, M) have the same count of negative eigenvalues on the free displacements (M is
positive definite there; the Dirichlet rows add positive pivots), and K_s positive definite is
the stability criterion for the conservative part of the load.  A rise of the count between two
steps is a critical point passed, found whether or not its eigenvalue is among the n computed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc
from slepc4py import SLEPc

from .newton import assemble_free

# |phi . f| / (|phi| |f|) below this: the mode is orthogonal to the load, a bifurcation.
# Measured: bifurcations 3e-12 (ring), 4e-6 and 3e-5 (the column's mesh imperfection at 2 and
# 1.4 mm); limit points 0.28 (the sphere, mode and load both radial everywhere) and 6.3e-3 (the
# EcoFlex 8-10-16 block force, a load on the cavity against a mode of the whole body).  The
# cosine is small for a limit point whose load acts on a small part of the body, so the bound
# sits between the two groups, not near 1.
BIFURCATION_ALIGNMENT = 1e-3


@dataclass
class CriticalPoint:
    t: float  # load parameter where the lowest eigenvalue crosses zero (linear in t between the steps)
    step: int  # the first converged step past it
    kind: str  # "limit" | "bifurcation" | "unresolved" (found by the inertia count, mode not computed)
    # |phi . f| / (|phi| |f|) of the mode at the step nearer the crossing; None for a mode
    # antisymmetric about a mirror plane (a bifurcation by symmetry: on the whole body a symmetric
    # load is orthogonal to it, on the half model the product does not show that)
    load_alignment: float | None
    eigenvalues_MPa_mm2: tuple[float, float]  # the lowest eigenvalue on either side
    # int phi dX / int |phi| dX: a mode symmetric about a symmetry plane of the body has no
    # mean component normal to it; a sideways (lateral) mode has one
    mode_mean_direction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mode_file: str = ""


@dataclass
class StabilityMonitor:
    """Computes the ``n`` eigenvalues of the tangent nearest zero after every converged step,
    and records where the lowest crosses zero (``critical``)."""

    dR: fem.FormMetaClass
    R: fem.FormMetaClass
    u: fem.Function
    bcs: list
    n: int
    # the load vector (its ufl form): dR/dp of a volume-controlled cavity's pressure p (the
    # eigenvalues are then those of the displacement block, the pressure-controlled tangent,
    # whose zero is the pressure's extremum along the volume path), else the loads' dR/dt
    # (Mechanics.load_vector); None when no load depends on t
    load_vector: Any = None
    # the bcs are those of the modes antisymmetric about a mirror plane (Mechanics.antisymmetric_bcs)
    antisymmetric: bool = False
    history: list[tuple[float, float]] = field(default_factory=list)  # (t, lowest eigenvalue)
    critical: list[CriticalPoint] = field(default_factory=list)
    eigen_s: float = 0.0
    modes: dict[int, PETSc.Vec] = field(default_factory=dict)  # critical point index -> mode
    # the number of negative eigenvalues of K_s at each converged step (t, count)
    counts: list[tuple[float, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        V = self.u.function_space
        comm = V.mesh.comm
        self.K = fpetsc.create_matrix(self.dR)
        w, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        self.M = fpetsc.assemble_matrix(fem.form(ufl.inner(w, v) * ufl.dx), self.bcs, diagonal=0.0)
        self.M.assemble()
        self._prev = self.K.createVecRight()
        self._f = fpetsc.create_vector(self.R)
        self._load = fem.form(self.load_vector) if self.load_vector is not None else None
        self._mode = fem.Function(V)
        self._mean = [fem.form(self._mode[i] * ufl.dx) for i in range(3)]
        self._size = fem.form(ufl.sqrt(ufl.inner(self._mode, self._mode)) * ufl.dx)
        eps = SLEPc.EPS().create(comm)
        eps.setOptionsPrefix("spa_stability_")
        eps.setOperators(self.K, self.M)
        eps.setProblemType(SLEPc.EPS.ProblemType.GNHEP)
        eps.setDimensions(self.n, max(2 * self.n + 1, self.n + 8))
        eps.setTarget(0.0)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        eps.setTolerances(1e-8, 200)
        st = eps.getST()
        st.setType(SLEPc.ST.Type.SINVERT)
        st.setShift(0.0)
        ksp = st.getKSP()
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        self.eps = eps
        self._prev_value: float | None = None
        # K_s = (K + K^T) / 2 and its LDL^T factorization, for the inertia count (the matrices
        # are made at the first count: a transpose needs an assembled K)
        self._Kt: PETSc.Mat | None = None
        self._Ks: PETSc.Mat | None = None
        # MUMPS reads its ICNTLs at each symbolic factorization, from the options database:
        # ICNTL(13) = 1 (no ScaLAPACK root) makes MatGetInertia global in parallel, ICNTL(24) = 1
        # detects null pivots instead of leaving tiny ones
        opts = PETSc.Options()
        opts["spa_inertia_mat_mumps_icntl_13"] = 1
        opts["spa_inertia_mat_mumps_icntl_24"] = 1
        pc = PETSc.PC().create(comm)
        pc.setOptionsPrefix("spa_inertia_")
        pc.setType("cholesky")
        pc.setFactorSolverType("mumps")
        self._inertia_pc = pc

    def negative_count(self) -> int:
        """The number of negative eigenvalues of K_s = (K + K^T) / 2 at the K last assembled."""
        if self._Kt is None:  # an empty Mat: petsc4py's transpose() without one is in place
            self._Kt = PETSc.Mat()
        self.K.transpose(self._Kt)  # a new matrix the first time, reused after
        # K_s made again each step: in parallel K^T's off-process columns are laid out unlike K's,
        # so the sum takes the general (pattern-merging) path
        if self._Ks is not None:
            self._Ks.destroy()
        self._Ks = self.K.copy()
        self._Ks.axpy(1.0, self._Kt, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        self._Ks.scale(0.5)
        self._Ks.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        pc = self._inertia_pc
        pc.setOperators(self._Ks)
        pc.setUp()
        negative, _zero, _positive = pc.getFactorMatrix().getInertia()
        return int(negative)

    def _eigenvalues(self) -> list[tuple[float, PETSc.Vec]]:
        self.K.zeroEntries()
        fpetsc.assemble_matrix(self.K, self.dR, self.bcs)
        self.K.assemble()
        self.eps.setOperators(self.K, self.M)
        self.eps.solve()
        found = []
        for i in range(self.eps.getConverged()):
            vec = self.K.createVecRight()
            value = self.eps.getEigenpair(i, vec)
            found.append((float(value.real), vec))
        if not found:
            raise RuntimeError(f"stability: SLEPc found no eigenvalue of the tangent "
                               f"(reason {self.eps.getConvergedReason()})")
        return sorted(found, key=lambda p: p[0])

    def _load_alignment(self, phi: PETSc.Vec) -> float:
        """|phi . f| / (|phi| |f|) with f the load vector at the step's state; nan
        without one."""
        if self._load is None:
            return math.nan
        assemble_free(self._f, self._load, self.bcs)
        nf, nphi = self._f.norm(), phi.norm()
        return abs(phi.dot(self._f)) / (nf * nphi) if nf > 0 and nphi > 0 else math.nan

    def _mean_direction(self, phi: PETSc.Vec) -> tuple[float, float, float]:
        phi.copy(self._mode.vector)
        self._mode.x.scatter_forward()
        comm = self.u.function_space.mesh.comm
        size = comm.allreduce(fem.assemble_scalar(self._size), op=MPI.SUM)
        mean = [comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM) / size for f in self._mean]
        return (mean[0], mean[1], mean[2])

    def update(self, t: float, step: int) -> float:
        """The lowest eigenvalue (MPa/mm^2) at the converged state of load parameter t."""
        t0 = time.perf_counter()
        pairs = self._eigenvalues()
        value, vec = pairs[0]
        count = self.negative_count()
        prev_count = self.counts[-1][1] if self.counts else 0
        self.counts.append((t, count))
        prev = self._prev_value
        if prev is not None and prev > 0.0 >= value:
            t_prev = self.history[-1][0]
            t_c = t_prev + (t - t_prev) * prev / (prev - value)
            near_vec, near_t = (self._prev, t_prev) if abs(prev) < abs(value) else (vec, t)
            align = None if self.antisymmetric else self._load_alignment(near_vec)
            kind = "bifurcation" if align is None or align < BIFURCATION_ALIGNMENT else "limit"
            self.modes[len(self.critical)] = near_vec.copy()
            self.critical.append(CriticalPoint(t_c, step, kind, align, (prev, value), self._mean_direction(near_vec)))
        elif count > prev_count:
            # a crossing the n eigenvalues nearest zero did not show: located to the interval from
            # the last step (the path's start t = 0, a stable reference state, before the first)
            t_prev = self.history[-1][0] if self.history else 0.0
            for _ in range(count - prev_count):
                self.critical.append(CriticalPoint(0.5 * (t_prev + t), step, "unresolved", None,
                                                   (prev if prev is not None else math.nan, value)))
        vec.copy(self._prev)
        self._prev_value = value
        self.history.append((t, value))
        self.eigen_s += time.perf_counter() - t0
        return value

    def near_singular(self, describe: Callable[[float], str]) -> str:
        """Why a ramp that ended short may have ended at a critical point: the lowest eigenvalue
        fell below a tenth of its largest value on the path and extrapolates to zero just ahead
        (linearly from the last two steps); or the tangent has negative eigenvalues (the path
        walked on along an unstable branch); or '' if neither."""
        if self.counts and self.counts[-1][1] > 0:
            first = next(t for t, c in self.counts if c > 0)
            return (f"the tangent has {self.counts[-1][1]} negative eigenvalue(s) (the inertia of its symmetric "
                    f"part), from {describe(first)} on: the ramp ended on an unstable branch, past a critical point "
                    "of the structure (a bifurcation that load stepping walks past, or a limit point)")
        if len(self.history) < 2:
            return ""
        (t1, w1), (t2, w2) = self.history[-2:]
        top = max(w for _, w in self.history)
        if not (0.0 < w2 < w1 and w2 < 0.1 * top):
            return ""
        t_zero = t2 + (t2 - t1) * w2 / (w1 - w2)
        return (f"the tangent's lowest eigenvalue fell to {w2 / top:.2g} of its largest on the path and extrapolates "
                f"to zero at {describe(t_zero)}: the path ends at a critical point of the structure (a limit point "
                "that load stepping cannot pass, or a bifurcation), not at a failure of the linear solver")

    def record(self, describe: Callable[[float], str]) -> dict[str, Any]:
        return {"eigenvalues": self.n, "eigen_s": self.eigen_s, "unit": "MPa/mm^2",
                "problem": "K phi = omega M phi, M the L2 Gram matrix; shift-invert about 0 (MUMPS)",
                "bifurcation_alignment_below": BIFURCATION_ALIGNMENT,
                "negative_count": "the negative eigenvalues of (K + K^T) / 2 (inertia of MUMPS LDL^T)",
                "negative_counts": [[t, c] for t, c in self.counts],
                "critical_points": [{"t": c.t, "at": describe(c.t), "step": c.step, "kind": c.kind,
                                     "load_alignment": c.load_alignment,
                                     "eigenvalues_either_side_MPa_mm2": list(c.eigenvalues_MPa_mm2),
                                     "mode_mean_direction": list(c.mode_mean_direction),
                                     "mode_file": c.mode_file} for c in self.critical]}

    def mode_function(self, index: int, V: fem.FunctionSpace) -> fem.Function:
        """The critical mode ``index`` as a displacement field scaled to a largest nodal value of 1."""
        phi = fem.Function(V, name="critical_mode")
        self.modes[index].copy(phi.vector)
        phi.x.scatter_forward()
        top = V.mesh.comm.allreduce(float(np.max(np.abs(phi.x.array))) if phi.x.array.size else 0.0,
                                    op=MPI.MAX)
        if top > 0:
            phi.x.array[:] /= top
        return phi
