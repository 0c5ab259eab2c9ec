"""The bordered Newton solve: one global unknown beside the displacement and one constraint,
one factorization of the tangent shared by the block elimination.  Two strategies use it: the
volume-controlled cavity (the unknown is its pressure) and arc-length continuation (the unknown
is the load parameter)."""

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

from .newton import NewtonResult, NewtonSolver, assemble_free


class BorderedNewton(NewtonSolver):
    """Newton on (u, q): the displacement and one global unknown q, with one constraint g = 0.

        [[K, r], [c^T, c_q]] [du, dq] = -[R, g],   K = dR/du, r = dR/dq, c = dg/du, c_q = dg/dq,

    solved by block elimination with one factorization of K and two back-substitutions,
        K a = -R,  K b = -r,  dq = -(g + c.a) / (c.b + c_q),  du = a + dq b,
    which stays regular where K is regular, also where the load passes an extremum along the
    path (there dq/ds = 0 and pressure control fails).  A trial update that inverts an element
    (det F <= 0) is halved, as in the pressure-controlled solver, and dq with it.

    A subclass says what q and g are: ``_evaluate`` assembles R into self.b and r into self.r and
    returns (||R||, g, the tolerance on ||R||, the tolerance on |g|); ``_gradient`` gives (c, c_q)
    at the state; ``_shift(dq)`` moves q; ``_converged_state`` keeps what a reset returns to.
    """

    name = "bordered"

    def __init__(self, R: ufl.Form, dR: ufl.Form, u: fem.Function, bcs: list, spec: SolverSpec,
                 min_jacobian: Callable[[fem.Function], float] | None = None) -> None:
        self.ksp: PETSc.KSP | None = None
        super().__init__(R, dR, u, bcs, spec, min_jacobian=min_jacobian)
        self.r = self.b.duplicate()  # dR/dq, the load vector of the unknown

    def reset(self) -> None:
        """A fresh SNES (its KSP/LU does the two solves)."""
        super().reset()
        self.ksp = self.snes.getKSP()
        self.ksp.setOperators(self.A)

    def _evaluate(self) -> tuple[float, float, float, float]:
        raise NotImplementedError

    def _gradient(self) -> tuple[PETSc.Vec, float]:
        raise NotImplementedError

    def _shift(self, dq: float) -> None:
        raise NotImplementedError

    def _converged_state(self) -> None:
        pass

    def tangent_predict(self) -> bool:
        """No tangent predictor: the bordered system's extra unknown is not in the KSP's
        factorization (the ramp falls back to the secant)."""
        return False

    def solve(self) -> NewtonResult:
        assert self.ksp is not None
        t_start = time.perf_counter()
        self.timers["assemble_s"] = 0.0
        self._cut_where = ""
        a, b, du = self.x.duplicate(), self.x.duplicate(), self.x.duplicate()
        res_norm = math.inf
        try:
            self.u.vector.copy(self.x)
            for it in range(self.spec.max_it + 1):
                res_norm, g, tol, g_tol = self._evaluate()
                if not (math.isfinite(res_norm) and math.isfinite(g)):
                    return self._fail(it, math.inf, "non-finite residual")
                if res_norm <= tol and abs(g) <= g_tol:
                    self._converged_state()
                    self._release_options()
                    wall = time.perf_counter() - t_start
                    return NewtonResult(True, it, res_norm, f"converged_{self.name}", 2 * it,
                                        self.timers["assemble_s"], wall - self.timers["assemble_s"])
                if it == self.spec.max_it:
                    break
                self._jacobian(None, self.x, self.A, self.A)
                c, c_q = self._gradient()
                self.b.scale(-1.0)  # both right-hand sides are reassembled next iteration
                self.r.scale(-1.0)
                self.ksp.solve(self.b, a)
                self.ksp.solve(self.r, b)
                den = c.dot(b) + c_q
                if den == 0.0 or not math.isfinite(den):
                    return self._fail(it, res_norm, "singular bordered system (c . b + c_q = 0)")
                dq = -(g + c.dot(a)) / den
                # The update, in the pre-check's convention x_new = x - y: y = -(a + dq b).
                a.copy(du)
                du.axpy(dq, b)
                du.scale(-1.0)
                cuts = self.cuts
                if self.min_jacobian is not None:
                    self._domain_precheck(self.x, du)  # halves y until det F > 0
                self.x.axpy(-1.0, du)
                self._sync(self.x)
                self._shift(dq * 0.5 ** (self.cuts - cuts))
        except PETSc.Error as exc:
            return self._fail(0, math.inf, f"PETSc error {exc.ierr}")
        finally:
            for v in (a, b, du):
                v.destroy()
        return self._fail(self.spec.max_it, res_norm, "diverged_max_it", where=True)

    def _fail(self, its: int, norm: float, reason: str, where: bool = False) -> NewtonResult:
        """A failed solve; ``where``: self.b holds the last iterate's residual, to be located."""
        self._release_options()
        self._sync(self.x)
        return NewtonResult(False, its, norm, reason, where=self.where(residual_ready=True) if where else "")


class VolumeControlledNewton(BorderedNewton):
    """The bordered solve for a cavity whose enclosed volume is prescribed: q = p, its pressure.

        R(u, p) = 0,        g = V(u) - V* = 0,    r = dR/dp (the unit-pressure follower load),
        c = dV/du, c_q = 0.

    Converged when ||R|| <= max(atol, rtol ||p r||) (the residual against the pressure load)
    and |g| <= rtol V*.
    """

    name = "bordered"

    def __init__(self, R: ufl.Form, dR: ufl.Form, u: fem.Function, bcs: list, spec: SolverSpec, control: Any,
                 min_jacobian: Callable[[fem.Function], float] | None = None) -> None:
        self.control = control
        self.p_converged = float(control.p.value)
        self.c = fpetsc.create_vector(control.dvolume)
        super().__init__(R, dR, u, bcs, spec, min_jacobian=min_jacobian)

    def reset(self) -> None:
        """A fresh SNES, and the pressure back at its last converged value."""
        super().reset()
        self.control.p.value = self.p_converged

    def _vector(self, vec: PETSc.Vec, form: Any) -> PETSc.Vec:
        return assemble_free(vec, form, self.bcs)  # no load and no constraint row at fixed dofs

    def _volume(self) -> float:
        return self.comm.allreduce(fem.assemble_scalar(self.control.volume), op=MPI.SUM)

    def _evaluate(self) -> tuple[float, float, float, float]:
        ctl = self.control
        self._residual(None, self.x, self.b)  # b = R(u, p) with the constraint rows zeroed
        self._vector(self.r, ctl.dR_dp)
        tol = max(self.spec.atol, self.spec.rtol * abs(float(ctl.p.value)) * self.r.norm())
        return self.b.norm(), self._volume() - ctl.target_mm3, tol, self.spec.rtol * abs(ctl.target_mm3)

    def _gradient(self) -> tuple[PETSc.Vec, float]:
        return self._vector(self.c, self.control.dvolume), 0.0

    def _shift(self, dq: float) -> None:
        self.control.p.value = float(self.control.p.value) + dq

    def _converged_state(self) -> None:
        self.p_converged = float(self.control.p.value)


class ArcLengthNewton(BorderedNewton):
    """The bordered solve along a load path by arc length: q = lam, the path's load parameter,
    with Riks' normal-plane constraint

        R(u, lam) = 0,     g(u, lam) = du_p . (u - u_n) + psi^2 dlam_p (lam - lam_n) - ds^2 = 0,

    (u_n, lam_n) the last converged state and (du_p, dlam_p) the predictor increment of arc
    length ds, |du_p|^2 + psi^2 dlam_p^2 = ds^2: the corrections stay in the plane normal to the
    predictor, so the iteration passes limit points of lam (there d lam / ds = 0).  r = dR/dlam
    is the loads' own load vector (``fem.loads``; each term is linear in its parameter),
    c = du_p, c_q = psi^2 dlam_p.  The predictor is the tangent, K du_t = -r,
    du_p = dlam_p du_t, dlam_p = +-ds / sqrt(|du_t|^2 + psi^2), its sign that of the previous
    increment's projection on it.  psi^2 = |du_t|^2 at the reference state: at the start the
    load and the displacement weigh the same.  Converged when ||R|| <= max(atol, rtol ||lam r||)
    and |g| <= rtol ds^2.
    """

    name = "arc_length"

    def __init__(self, R: ufl.Form, dR: ufl.Form, u: fem.Function, bcs: list, spec: SolverSpec,
                 set_load: Callable[[float], None], load_vector: ufl.Form | None,
                 min_jacobian: Callable[[fem.Function], float] | None = None) -> None:
        """``set_load(lam)`` sets every load at lam; ``load_vector`` is dR/dlam there (UFL, e.g.
        ``Mechanics.load_vector``), None when no load depends on lam (then there is no path)."""
        self.set_load = set_load
        self.load_form = fem.form(load_vector) if load_vector is not None else None
        self.lam = self.lam_n = 0.0
        self.psi2 = self.ds = self.dlam_p = self.dlam_prev = 0.0
        super().__init__(R, dR, u, bcs, spec, min_jacobian=min_jacobian)
        self.u_n, self.du_p, self.du_prev = self.x.duplicate(), self.x.duplicate(), self.x.duplicate()
        self._diff = self.x.duplicate()
        self.u.vector.copy(self.u_n)
        self.du_prev.set(0.0)

    def _load_vector(self, x: PETSc.Vec) -> None:
        """self.b = R(x, lam) and self.r = dR/dlam at (x, lam), zero at the fixed dofs."""
        self._residual(None, x, self.b)  # syncs x into u first: the load vector reads it
        if self.load_form is None:
            self.r.set(0.0)
        else:
            assemble_free(self.r, self.load_form, self.bcs)

    def tangent(self) -> tuple[PETSc.Vec, float]:
        """(du_t, |du_t|^2) at the converged state: K du_t = -dR/dlam."""
        assert self.ksp is not None
        self.u.vector.copy(self.x)
        self._load_vector(self.x)
        self._jacobian(None, self.x, self.A, self.A)
        du_t = self.x.duplicate()
        self.r.scale(-1.0)
        self.ksp.solve(self.r, du_t)
        return du_t, du_t.dot(du_t)

    def start(self) -> float:
        """At the reference state: psi^2 = |du_t|^2, which is returned."""
        self.set_load(self.lam)  # every load at lam = 0, its rate dR/dlam with it
        du_t, self.psi2 = self.tangent()
        du_t.destroy()
        return self.psi2

    def predict(self, ds: float) -> None:
        """Set the predictor of arc length ds from the converged state and move (u, lam) to it."""
        du_t, nt = self.tangent()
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

    def _evaluate(self) -> tuple[float, float, float, float]:
        self._load_vector(self.x)
        self.x.copy(self._diff)
        self._diff.axpy(-1.0, self.u_n)
        g = self.du_p.dot(self._diff) + self.psi2 * self.dlam_p * (self.lam - self.lam_n) - self.ds ** 2
        tol = max(self.spec.atol, self.spec.rtol * abs(self.lam) * self.r.norm())
        return self.b.norm(), g, tol, self.spec.rtol * self.ds ** 2

    def _gradient(self) -> tuple[PETSc.Vec, float]:
        return self.du_p, self.psi2 * self.dlam_p

    def _shift(self, dq: float) -> None:
        self.lam += dq
        self.set_load(self.lam)
