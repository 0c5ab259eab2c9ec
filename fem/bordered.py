"""The bordered Newton solve: a global unknown beside the displacement, one factorization of
the tangent shared by the block elimination (volume control today)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from scenes import SolverSpec

from .newton import NewtonResult, NewtonSolver


class VolumeControlledNewton(NewtonSolver):
    """Newton on (u, p) for a cavity whose enclosed volume is prescribed: p is a global unknown.

        R(u, p) = 0,        C(u) = V(u) - V* = 0,

    bordered Jacobian [[K, r], [c^T, 0]] with K = dR/du (at the current p, load stiffness
    included), r = dR/dp (the unit-pressure follower load) and c = dV/du.  It is solved by
    block elimination with one factorization of K and two back-substitutions,
        K a = -R,  K b = -r,  dp = (V* - V - c.a) / (c.b),  du = a + dp b,
    which stays regular through a pressure maximum (there dp/dV = 0 and pressure control
    fails), as long as K itself is not singular.  Converged when ||R|| <= max(atol, rtol
    ||p r||) (the residual against the pressure load) and |C| <= rtol V*.  A trial update that
    inverts an element (det F <= 0) is halved, as in the pressure-controlled solver.
    """

    def __init__(self, R: ufl.Form, dR: ufl.Form, u: fem.Function, bcs: list, spec: SolverSpec, control: Any,
                 min_jacobian: Callable[[fem.Function], float] | None = None) -> None:
        self.control = control
        self.p_converged = float(control.p.value)
        self.r = fpetsc.create_vector(control.dR_dp)
        self.c = fpetsc.create_vector(control.dvolume)
        self.ksp: PETSc.KSP | None = None
        super().__init__(R, dR, u, bcs, spec, min_jacobian=min_jacobian)

    def reset(self) -> None:
        """A fresh SNES (its KSP/LU does the two solves), and the pressure back at its last
        converged value."""
        super().reset()
        self.ksp = self.snes.getKSP()
        self.ksp.setOperators(self.A)
        self.control.p.value = self.p_converged

    def _vector(self, vec: PETSc.Vec, form: Any) -> PETSc.Vec:
        with vec.localForm() as loc:
            loc.set(0.0)
        fpetsc.assemble_vector(vec, form)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fpetsc.set_bc(vec, self.bcs, scale=0.0)  # no load and no constraint row at fixed dofs
        return vec

    def _volume(self) -> float:
        return self.comm.allreduce(fem.assemble_scalar(self.control.volume), op=MPI.SUM)

    def solve(self) -> NewtonResult:
        assert self.ksp is not None
        t_start = time.perf_counter()
        self.timers["assemble_s"] = 0.0
        a, b, du = self.x.duplicate(), self.x.duplicate(), self.x.duplicate()
        ctl, p = self.control, self.control.p
        res_norm = math.inf
        try:
            for it in range(self.spec.max_it + 1):
                self.u.vector.copy(self.x)
                self._residual(None, self.x, self.b)  # b = R(u, p) with the constraint rows zeroed
                self._vector(self.r, ctl.dR_dp)
                res_norm = self.b.norm()
                C = self._volume() - ctl.target_mm3
                if not (math.isfinite(res_norm) and math.isfinite(C)):
                    return self._fail(it, math.inf, "non-finite residual")
                tol = max(self.spec.atol, self.spec.rtol * abs(float(p.value)) * self.r.norm())
                if res_norm <= tol and abs(C) <= self.spec.rtol * abs(ctl.target_mm3):
                    self.p_converged = float(p.value)
                    self._release_options()
                    wall = time.perf_counter() - t_start
                    return NewtonResult(True, it, res_norm, "converged_bordered", 2 * it,
                                        self.timers["assemble_s"], wall - self.timers["assemble_s"])
                if it == self.spec.max_it:
                    break
                self._jacobian(None, self.x, self.A, self.A)
                self._vector(self.c, ctl.dvolume)
                self.b.scale(-1.0)  # both right-hand sides are reassembled next iteration
                self.r.scale(-1.0)
                self.ksp.solve(self.b, a)
                self.ksp.solve(self.r, b)
                cb = self.c.dot(b)
                if cb == 0.0 or not math.isfinite(cb):
                    return self._fail(it, res_norm, "singular bordered system (c . b = 0)")
                dp = (-C - self.c.dot(a)) / cb
                # The update, in the pre-check's convention x_new = x - y: y = -(a + dp b).
                a.copy(du)
                du.axpy(dp, b)
                du.scale(-1.0)
                cuts = self.cuts
                if self.min_jacobian is not None:
                    self._domain_precheck(self.x, du)  # halves y until det F > 0
                self.x.axpy(-1.0, du)
                self._sync(self.x)
                p.value = float(p.value) + dp * 0.5 ** (self.cuts - cuts)
        except PETSc.Error as exc:
            return self._fail(0, math.inf, f"PETSc error {exc.ierr}")
        finally:
            for v in (a, b, du):
                v.destroy()
        return self._fail(self.spec.max_it, res_norm, "diverged_max_it")

    def _fail(self, its: int, norm: float, reason: str) -> NewtonResult:
        self._release_options()
        self._sync(self.x)
        return NewtonResult(False, its, norm, reason)




class ArcLengthNewton(NewtonSolver):
    """Newton on (u, lam) along the load path's parameter lam, with Riks' normal-plane constraint.

        R(u, lam) = 0,     g(u, lam) = du_p . (u - u_n) + psi^2 dlam_p (lam - lam_n) - ds^2 = 0,

    (u_n, lam_n) the last converged state and (du_p, dlam_p) the predictor increment of arc
    length ds, |du_p|^2 + psi^2 dlam_p^2 = ds^2: the corrections stay in the plane normal to the
    predictor, so the iteration passes limit points of lam (there d lam / ds = 0).  The same
    block elimination as the volume control, with f = dR/dlam (by differences; the follower
    pressure and gravity are linear in their load, so it is exact to round-off):
        K a = -R,  K b = -f,  dlam = -(g + du_p . a) / (du_p . b + psi^2 dlam_p),  du = a + dlam b.
    The predictor is the tangent, K du_t = -f, du_p = dlam_p du_t, dlam_p = +-ds / sqrt(|du_t|^2 +
    psi^2), its sign that of the previous increment's projection on it.  psi^2 = |du_t|^2 at the
    reference state: at the start the load and the displacement weigh the same.
    Converged when ||R|| <= max(atol, rtol ||lam f||) and |g| <= rtol ds^2.
    """

    def __init__(self, R: ufl.Form, dR: ufl.Form, u: fem.Function, bcs: list, spec: SolverSpec,
                 set_load: Callable[[float], None], lam_scale: float,
                 min_jacobian: Callable[[fem.Function], float] | None = None) -> None:
        self.set_load, self.h = set_load, 1e-7 * lam_scale
        self.lam = self.lam_n = 0.0
        self.psi2 = 0.0
        self.ds = 0.0
        self.dlam_p = 0.0
        self.ksp: PETSc.KSP | None = None
        super().__init__(R, dR, u, bcs, spec, min_jacobian=min_jacobian)
        self.f, self.r0 = self.b.duplicate(), self.b.duplicate()
        self.u_n, self.du_p, self.du_prev = self.x.duplicate(), self.x.duplicate(), self.x.duplicate()
        self.u.vector.copy(self.u_n)
        self.du_prev.set(0.0)
        self.dlam_prev = 0.0

    def reset(self) -> None:
        super().reset()
        self.ksp = self.snes.getKSP()
        self.ksp.setOperators(self.A)

    def _load_vector(self, x: PETSc.Vec) -> None:
        """self.f = dR/dlam at (x, lam), by a forward difference; self.b = R(x, lam)."""
        self.set_load(self.lam + self.h)
        self._residual(None, x, self.f)
        self.set_load(self.lam)
        self._residual(None, x, self.b)
        self.f.axpy(-1.0, self.b)
        self.f.scale(1.0 / self.h)

    def tangent(self) -> tuple[PETSc.Vec, float]:
        """(du_t, |du_t|^2) at the converged state: K du_t = -f (its factorization is reused by
        the first correction)."""
        assert self.ksp is not None
        self.u.vector.copy(self.x)
        self._load_vector(self.x)
        self._jacobian(None, self.x, self.A, self.A)
        du_t = self.x.duplicate()
        self.f.scale(-1.0)
        self.ksp.solve(self.f, du_t)
        return du_t, du_t.dot(du_t)

    def predict(self, ds: float) -> None:
        """Set the predictor of arc length ds from the converged state and move (u, lam) to it."""
        du_t, nt = self.tangent()
        if self.psi2 == 0.0:
            self.psi2 = nt
        sign = 1.0 if self.du_prev.dot(du_t) + self.psi2 * self.dlam_prev >= 0.0 else -1.0
        self.ds = ds
        self.dlam_p = sign * ds / math.sqrt(nt + self.psi2)
        du_t.copy(self.du_p)
        self.du_p.scale(self.dlam_p)
        du_t.destroy()
        self.u_n.copy(self.x)
        self.x.axpy(1.0, self.du_p)
        self.lam = self.lam_n + self.dlam_p
        self._sync(self.x)
        self.set_load(self.lam)

    def accept(self) -> None:
        """The current state converged: it becomes (u_n, lam_n)."""
        self.u.vector.copy(self.du_prev)
        self.du_prev.axpy(-1.0, self.u_n)
        self.dlam_prev = self.lam - self.lam_n
        self.u.vector.copy(self.u_n)
        self.lam_n = self.lam

    def restore(self) -> None:
        """Back to the last converged state (after a failed step)."""
        self.u_n.copy(self.u.vector)
        self.u.x.scatter_forward()
        self.lam = self.lam_n
        self.set_load(self.lam)
        self.reset()

    def solve(self) -> NewtonResult:
        assert self.ksp is not None
        t_start = time.perf_counter()
        self.timers["assemble_s"] = 0.0
        a, b, du, diff = self.x.duplicate(), self.x.duplicate(), self.x.duplicate(), self.x.duplicate()
        res_norm = math.inf
        try:
            self.u.vector.copy(self.x)
            for it in range(self.spec.max_it + 1):
                self._load_vector(self.x)
                res_norm = self.b.norm()
                self.x.copy(diff)
                diff.axpy(-1.0, self.u_n)
                g = self.du_p.dot(diff) + self.psi2 * self.dlam_p * (self.lam - self.lam_n) - self.ds ** 2
                if not (math.isfinite(res_norm) and math.isfinite(g)):
                    return self._fail(it, math.inf, "non-finite residual")
                tol = max(self.spec.atol, self.spec.rtol * abs(self.lam) * self.f.norm())
                if res_norm <= tol and abs(g) <= self.spec.rtol * self.ds ** 2:
                    self._release_options()
                    wall = time.perf_counter() - t_start
                    return NewtonResult(True, it, res_norm, "converged_arc_length", 2 * it,
                                        self.timers["assemble_s"], wall - self.timers["assemble_s"])
                if it == self.spec.max_it:
                    break
                self._jacobian(None, self.x, self.A, self.A)
                self.b.scale(-1.0)
                self.f.scale(-1.0)
                self.ksp.solve(self.b, a)
                self.ksp.solve(self.f, b)
                den = self.du_p.dot(b) + self.psi2 * self.dlam_p
                if den == 0.0 or not math.isfinite(den):
                    return self._fail(it, res_norm, "singular bordered system")
                dlam = -(g + self.du_p.dot(a)) / den
                a.copy(du)
                du.axpy(dlam, b)
                du.scale(-1.0)  # the pre-check's convention x_new = x - y
                cuts = self.cuts
                if self.min_jacobian is not None:
                    self._domain_precheck(self.x, du)
                self.x.axpy(-1.0, du)
                self._sync(self.x)
                self.lam += dlam * 0.5 ** (self.cuts - cuts)
                self.set_load(self.lam)
        except PETSc.Error as exc:
            return self._fail(0, math.inf, f"PETSc error {exc.ierr}")
        finally:
            for v in (a, b, du, diff):
                v.destroy()
        return self._fail(self.spec.max_it, res_norm, "diverged_max_it")

    def _fail(self, its: int, norm: float, reason: str) -> NewtonResult:
        self._release_options()
        self._sync(self.x)
        return NewtonResult(False, its, norm, reason)
