"""The Newton solve: PETSc SNES around the residual and tangent forms of a problem.

``NewtonSolver`` runs full Newton steps unless the scene names a line search.  It halves a trial
update until det F > 0, and fails a step as soon as the residual grows past its first two values
(the divergence test).  It may take chord iterations.  ``MinDetF`` is the det F check at the
quadrature points.  The bordered solve of a volume-controlled cavity (``fem.bordered``) builds on
it; the load stepping (``fem.stepping``) drives it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from scenes import SolverSpec

from .errors import SceneError
from .matis import SubdomainTangent
from .mumps_memory import analysis_memory_MiB, subdomain_memory_MiB
from .nullspace import field_split, rigid_body_modes
from .petsc_options import (
    available_memory_MiB,
    base_petsc_options,
    choose_linear,
    solver_memory_MiB,
    unused_petsc_options,
)
from .quadrature import points as quadrature_points

_SOLVER_COUNT = [0]


@dataclass
class NewtonResult:
    converged: bool
    iterations: int
    residual_norm: float
    reason: str
    linear_iterations: int = 0
    assemble_s: float = 0.0
    solve_s: float = 0.0
    where: str = ""  # of a failed solve: where its residual sits, where its updates were halved (fem.locate)


class NewtonSolver:
    """SNES on the forms (R, dR/du) of u with homogeneous or fixed Dirichlet conditions."""

    def __init__(self, R: ufl.Form, dR: ufl.Form, u: fem.Function, bcs: list, spec: SolverSpec,
                 jit_params: dict | None = None, min_jacobian: Callable[[fem.Function], float] | None = None,
                 fields: dict[str, np.ndarray] | None = None) -> None:
        """``fields``: the global indices of the owned DOFs of each field of a mixed unknown
        ({'u': ..., 'p': ...}, ``Mechanics.field_dofs``); the iterative path then splits by them."""
        self.comm = u.function_space.mesh.comm
        self.R = fem.form(R, jit_params=jit_params or {})
        self.dR = fem.form(dR, jit_params=jit_params or {})
        self.linear_choice = ""
        self.mumps_estimate_MiB: float | None = None  # MUMPS's analysis, for linear = "auto"
        self.bddc_estimate_MiB: float | None = None  # and of BDDC's subdomains, if MUMPS does not fit
        aij: PETSc.Mat | None = None
        self.subdomains: SubdomainTangent | None = None  # BDDC's subdomain matrices (fem.matis)
        self._bddc_failed = ""  # what linear = "auto" says if BDDC's analysis failed
        if spec.linear == "auto":  # by memory: MUMPS while it fits, then BDDC, GAMG (fem.petsc_options.choose_linear)
            V = u.function_space
            dofs = V.dofmap.index_map.size_global * V.dofmap.index_map_bs
            # MUMPS's own estimate for this tangent on these ranks (fem.mumps_memory); the matrix
            # assembled for it becomes the run's tangent matrix unless BDDC is chosen
            aij = fpetsc.create_matrix(self.dR)
            fpetsc.assemble_matrix(aij, self.dR, bcs)
            aij.assemble()
            failed = ""
            try:
                self.mumps_estimate_MiB = analysis_memory_MiB(aij, spec.petsc)[0]
            except RuntimeError as exc:  # the fit decides; a MUMPS run's own factorization then says what is wrong
                failed = f" (MUMPS's analysis failed, {exc}: the fit instead)"
            linear, self.linear_choice = choose_linear(dofs, available_memory_MiB(self.comm), ranks=self.comm.size,
                                                       mixed=bool(fields), mumps_MiB=self.mumps_estimate_MiB,
                                                       bddc_MiB=lambda: self._bddc_estimate(V, bcs, spec.petsc, dofs))
            self.linear_choice += failed + self._bddc_failed
            spec = dataclasses.replace(spec, linear=linear)
            if self.comm.rank == 0:
                print(self.linear_choice, flush=True)
        self.u, self.bcs, self.spec = u, bcs, spec
        self.min_jacobian = min_jacobian
        self.cuts = 0
        # fem.locate.Locator of the displacement space (set by the run): a failed solve then says
        # where; _cut_where is the cell of the last halved update of the current solve
        self.locator: Any = None
        self._cut_where = ""
        if spec.linear == "bddc":
            if fields:
                # the scene reader refuses this (scenes/load.py); a scene built in code is not read
                raise SceneError("scene.solver.linear = 'bddc': the displacement formulation only (this unknown "
                                 "is mixed; its tangent takes linear = 'mumps' or 'gamg')")
            # BDDC's operator is the sum of the ranks' subdomain (Neumann) matrices (fem.matis); auto's
            # estimate built them already
            if self.subdomains is None:
                self.subdomains = SubdomainTangent(self.dR, u.function_space, bcs)
            self.A = self.subdomains.matrix
            if aij is not None:
                aij.destroy()
        else:
            self.A = aij if aij is not None else fpetsc.create_matrix(self.dR)
            self.subdomains = None  # built for auto's estimate, not chosen
        self.b = fpetsc.create_vector(self.R)
        self.x = self.u.vector.copy()
        # the owned Dirichlet dofs, and a work vector for (x - g) on them (_lifting_needed)
        owned = [dofs[:n_owned] for dofs, n_owned in (bc.dof_indices() for bc in bcs)]
        self._owned_bc_dofs = np.concatenate([*owned, np.zeros(0, dtype=np.int32)])
        self._bc_gap = self.x.duplicate()
        self.fields = fields or {}
        self._split: list[tuple[str, PETSc.IS]] = []
        if spec.linear in ("gamg", "bddc") and not self.fields:
            # GAMG coarsens with the rigid-body modes; BDDC builds its face constraints from them
            self.A.setNearNullSpace(rigid_body_modes(u.function_space))
        elif self.fields:
            self._split = field_split(self.fields, u.function_space)
        self.timers = {"assemble_s": 0.0}
        self._history: list[float] = []  # ||R_k|| of the current solve
        self.reused = 0  # chord iterations (factorization reused), over the solver's life
        self.snes: PETSc.SNES | None = None
        self._later_checked = False  # MUMPS / multigrid / viewer keys: checked once, after the first solve
        self.reset()

    def _bddc_estimate(self, V: fem.FunctionSpace, bcs: list, petsc: dict[str, str], dofs: int) -> float:
        """BDDC's memory on this tangent and these ranks for ``linear = "auto"`` (MiB, summed): the
        subdomain matrices assembled (kept, should BDDC be chosen) and MUMPS's analysis of their
        factorizations (``fem.mumps_memory.subdomain_memory_MiB``).  The fit if the analysis fails."""
        self.subdomains = SubdomainTangent(self.dR, V, bcs)
        matrix = self.subdomains.assemble()
        try:
            self.bddc_estimate_MiB = subdomain_memory_MiB(matrix, self.subdomains.interface_blocks,
                                                          self.subdomains.block_size, petsc)[0]
        except RuntimeError as exc:  # said in linear_choice: the figure is then the fit, not an analysis
            self._bddc_failed = f" (BDDC's analysis failed, {exc}: its fit instead)"
            return solver_memory_MiB("bddc", dofs, self.comm.size)
        return self.bddc_estimate_MiB

    def reset(self) -> None:
        """A fresh SNES/KSP: after a failed step the factorization may hold garbage."""
        if self.snes is not None:
            self._release_options(keep_bddc=False)
            self.snes.destroy()
        _SOLVER_COUNT[0] += 1
        # An explicit prefix: without one, options set for "the" solver are silently ignored.
        prefix = f"spa{_SOLVER_COUNT[0]}_"
        opts = PETSc.Options()
        options = base_petsc_options(self.spec, mixed=bool(self.fields))
        for k, v in options.items():
            opts[prefix + k] = v
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(prefix)
        snes.setFunction(self._residual, self.b)
        snes.setJacobian(self._jacobian, self.A)
        if self.min_jacobian is not None:
            snes.setLineSearchPreCheck(self._domain_precheck)
        try:
            snes.setFromOptions()
            snes.setConvergenceTest(self._converged)
            snes.getKSP().setFromOptions()
        except PETSc.Error as exc:  # e.g. --petsc ksp_type=nonsense (PETSc error 86, unknown type)
            bad = {k: v for k, v in options.items() if k.endswith("_type")}
            raise SceneError(f"scene.solver.petsc / --petsc: PETSc refused the solver options (error {exc.ierr}; "
                             f"types given: {bad})") from None
        ksp = snes.getKSP()
        if ksp.getPC().getType() == "bddc":
            if self.subdomains is None:
                raise SceneError("scene.solver.petsc / --petsc pc_type=bddc: needs the subdomain matrices of "
                                 "scene.solver.linear = 'bddc'")
            # BDDC chooses its primal corners from the dof coordinates
            ksp.getPC().setCoordinates(self.subdomains.coordinates)
        if ksp.getPC().getType() == "fieldsplit":
            if not self._split:
                raise SceneError("scene.solver.petsc / --petsc pc_type=fieldsplit: needs the mixed formulation "
                                 "(scene.fidelity.*.formulation = 'mixed'), whose fields are u and p")
            ksp.getPC().setFieldSplitIS(*self._split)
        if ksp.getType() == "preonly" and ksp.getPC().getType() not in ("lu", "cholesky"):
            # one application of an iterative preconditioner is not a linear solve: Newton
            # would fail at the first step with a useless update
            raise SceneError(f"scene.solver.petsc / --petsc pc_type={ksp.getPC().getType()}: with ksp_type=preonly "
                             "the preconditioner is the whole linear solve and must factorize (lu, cholesky); "
                             "give a Krylov method too, e.g. ksp_type=gmres")
        # Options of the scene or --petsc that no SNES/KSP/PC read at setup are unknown keys
        # (typos); MUMPS (mat_), multigrid levels (mg_) and viewers (_view) read theirs later.
        later = [k for k in self.spec.petsc if k.startswith(("mat_", "mg_", "fieldsplit_")) or k.endswith("_view")]
        unread = unused_petsc_options(prefix, [k for k in self.spec.petsc if k not in later])
        if unread:
            raise SceneError(f"scene.solver.petsc / --petsc {unread[0]}: not an option this solver reads "
                             f"(SNES {snes.getType()}, KSP {ksp.getType()}, PC {ksp.getPC().getType()})")
        self._later_options = [] if self._later_checked else later
        self._pending_options = [prefix + k for k in options]
        self.snes = snes
        self.prefix = prefix
        self._primed = False  # a factorization made by prime(), not by a solve

    def _release_options(self, keep_bddc: bool = True) -> None:
        """The options database holds at most 512 entries.  Ours are read by SNES/KSP/PC at
        setFromOptions and by MUMPS at its first factorization, so after the first solve of a
        fresh SNES they can go.  BDDC's stay until the solver is rebuilt (``keep_bddc``): PCBDDC
        sets its subdomain solvers up again from the database at every new tangent (measured:
        without them the second load step's Schur complements were factored by Cholesky, the
        default, and hit a zero pivot)."""
        opts = PETSc.Options()
        if self._pending_options and self._later_options:
            for k in unused_petsc_options(self.prefix, self._later_options):
                if self.comm.rank == 0:
                    print(f"warning: scene.solver.petsc / --petsc {k}: PETSc did not read it in the first solve "
                          "(an unknown key?)", flush=True)
            self._later_options, self._later_checked = [], True
        if keep_bddc and self.subdomains is not None:
            return
        for key in self._pending_options:
            opts.delValue(key)
        self._pending_options = []

    def options(self) -> dict[str, Any]:
        return base_petsc_options(self.spec, mixed=bool(self.fields))

    def _converged(self, snes: PETSc.SNES, it: int, norms: tuple[float, float, float]) -> int:
        """PETSc's default test (||R_k|| <= max(atol, rtol ||R_0||), or a step ||dx|| < stol ||x||),
        with the tolerances read from the SNES, so option overrides hold; plus an early failure.

        A step fails as soon as, from the second iteration on, ||R_k|| exceeds both ||R_0|| and
        ||R_1||: Newton has then left its basin of attraction.  The first iterate may raise
        the residual (a follower load, the linear step of the first load increment), so it
        is exempt.  In the monitored bending-actuator runs no step that grew past that bound
        ever converged, and stopping there saves most of the max_it iterations of a failed step.
        """
        xnorm, ynorm, fnorm = norms
        rtol, atol, stol, _ = snes.getTolerances()
        reason = PETSc.SNES.ConvergedReason
        if it == 0:
            self._history = [fnorm]
            return reason.CONVERGED_FNORM_ABS if fnorm <= atol else reason.ITERATING
        self._history.append(fnorm)
        if fnorm <= atol:
            return reason.CONVERGED_FNORM_ABS
        if fnorm <= rtol * self._history[0]:
            return reason.CONVERGED_FNORM_RELATIVE
        if ynorm < stol * xnorm:
            return reason.CONVERGED_SNORM_RELATIVE
        if it >= 2 and fnorm > max(self._history[0], self._history[1]):
            return reason.DIVERGED_DTOL
        return reason.ITERATING

    def _domain_precheck(self, x: PETSc.Vec, y: PETSc.Vec) -> bool:
        """Halve the Newton update y (x_new = x - y) until det F > 0 at every quadrature point.

        Evaluating det F is several times cheaper than assembling a residual, and it keeps
        NaNs out of the residual and out of the next factorization altogether.
        """
        changed = False
        for _ in range(30):
            x.copy(self.u.vector)
            self.u.vector.axpy(-1.0, y)
            self.u.x.scatter_forward()
            if self.min_jacobian(self.u) > 0.0:
                break
            if not changed and self.locator is not None and isinstance(self.min_jacobian, MinDetF):
                self._cut_where = self.locator.cell(self.min_jacobian.values())
            y.scale(0.5)
            self.cuts += 1
            changed = True
        self._sync(x)
        return changed

    def _sync(self, x: PETSc.Vec) -> None:
        x.copy(self.u.vector)
        self.u.x.scatter_forward()

    def _lifting_needed(self, x: PETSc.Vec) -> bool:
        """Whether x misses a Dirichlet value g anywhere (all ranks).  The lifting adds
        -K[:, bc] (g - x)[bc] to the residual, exactly zero when x already holds g: then its pass
        over the cells (which packs every coefficient of the tangent form) can be skipped."""
        with self._bc_gap.localForm() as gap:
            gap.set(0.0)
        fpetsc.set_bc(self._bc_gap, self.bcs, x, -1.0)  # x - g on the Dirichlet dofs, 0 elsewhere
        local = bool(np.any(self._bc_gap.getArray(readonly=True)[self._owned_bc_dofs] != 0.0))
        return self.comm.allreduce(local, op=MPI.LOR)

    def _residual(self, snes: PETSc.SNES, x: PETSc.Vec, b: PETSc.Vec) -> None:
        t0 = time.perf_counter()
        self._sync(x)
        with b.localForm() as bl:
            bl.set(0.0)
        fpetsc.assemble_vector(b, self.R)
        if self._lifting_needed(x):
            fpetsc.apply_lifting(b, [self.dR], bcs=[self.bcs], x0=[x], scale=-1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fpetsc.set_bc(b, self.bcs, x, -1.0)
        self.timers["assemble_s"] += time.perf_counter() - t0

    def _jacobian(self, snes: PETSc.SNES, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat) -> None:
        h = self._history
        if snes is not None and len(h) >= 3 and h[-1] <= self.spec.jacobian_reuse_ratio * min(h[0], h[-2]):
            # Chord step: an untouched matrix keeps PETSc's factorization.  Near the solution
            # the tangent changes little, so the contraction stays linear and fast, and the
            # convergence test still judges the true residual.
            self.reused += 1
            return
        t0 = time.perf_counter()
        self._sync(x)
        if self.subdomains is not None:
            self.subdomains.assemble()  # into A, the same MATIS
            if self.snes is not None:  # also for the bordered solves, which call this without a SNES
                # PCBDDC frees the coordinates once it has chosen its corners; without them the
                # next set-up finds no primal vertex (measured: 4 subdomains, 28 FGMRES iterations on
                # the first tangent, no convergence in 300 on the same tangent set up again)
                self.snes.getKSP().getPC().setCoordinates(self.subdomains.coordinates)
        else:
            A.zeroEntries()
            fpetsc.assemble_matrix(A, self.dR, self.bcs)
            A.assemble()
        self.timers["assemble_s"] += time.perf_counter() - t0

    def tangent_predict(self) -> bool:
        """u <- u - K^-1 R(u) with the factorization of the last Newton iteration (no assembly
        of K): the tangent predictor of a load step, R at the new load and the converged u.
        False (u unchanged) if there is no factorization (a fresh solver) or the update is not
        admissible (non-finite, or det F <= 0)."""
        ksp = self.snes.getKSP() if self.snes is not None else None
        if ksp is None or not self._primed and (self.snes.getIterationNumber() == 0 or not self._history):
            return False
        self.u.vector.copy(self.x)
        self._residual(None, self.x, self.b)
        dx = self.x.duplicate()
        try:
            ksp.solve(self.b, dx)
        except PETSc.Error:
            return False
        if ksp.getConvergedReason() < 0 or not math.isfinite(dx.norm()):
            return False
        self.x.axpy(-1.0, dx)
        self._sync(self.x)
        if self.min_jacobian is not None and not self.min_jacobian(self.u) > 0.0:
            self.x.axpy(1.0, dx)
            self._sync(self.x)
            return False
        return True

    def prime(self) -> None:
        """Factor the tangent at the current u, for ``tangent_predict`` on a solver that has not
        solved yet (a path resumed from a checkpoint)."""
        assert self.snes is not None
        self.u.vector.copy(self.x)
        self._jacobian(None, self.x, self.A, self.A)
        ksp = self.snes.getKSP()
        ksp.setOperators(self.A)
        ksp.setUp()
        self._primed = True

    def residual_norm(self) -> float:
        """||R(u)|| at the current u (inf if not finite)."""
        self.u.vector.copy(self.x)
        self._residual(self.snes, self.x, self.b)
        n = self.b.norm()
        return n if math.isfinite(n) else math.inf

    def where(self, residual_ready: bool = False) -> str:
        """Where the current iterate's residual sits and where the solve last halved an update
        (empty without a locator).  ``residual_ready``: self.b already holds R at self.x."""
        if self.locator is None:
            return ""
        if not residual_ready:
            self._residual(None, self.x, self.b)
        parts = [self.locator.residual(self.b)]
        if self._cut_where:
            parts.append(f"last update halved for {self._cut_where}")
        return "; ".join(parts)

    def solve(self) -> NewtonResult:
        assert self.snes is not None
        self.timers["assemble_s"] = 0.0
        self._cut_where = ""
        if not math.isfinite(self.residual_norm()):
            return NewtonResult(False, 0, math.inf, "non-finite residual at the initial guess")
        self.u.vector.copy(self.x)
        t0 = time.perf_counter()
        try:
            self.snes.solve(None, self.x)
        except PETSc.Error as exc:  # a factorization error (e.g. a singular pivot)
            self._release_options()
            self.reset()
            return NewtonResult(False, self.snes.getIterationNumber(), math.inf, f"PETSc error {exc.ierr}")
        wall = time.perf_counter() - t0
        self._release_options()
        reason = self.snes.getConvergedReason()
        its = self.snes.getIterationNumber()
        fnorm = self.snes.getFunctionNorm()
        self._sync(self.x)
        ok = reason > 0 and math.isfinite(fnorm)
        where = "" if ok or not math.isfinite(fnorm) else self.where()
        return NewtonResult(ok, its, fnorm if math.isfinite(fnorm) else math.inf, _reason(reason),
                            self.snes.getLinearSolveIterations(), self.timers["assemble_s"],
                            wall - self.timers["assemble_s"], where)



def _reason(code: int) -> str:
    names = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if isinstance(v, int)}
    return names.get(code, str(code)).lower()


def assemble_free(vec: PETSc.Vec, form: Any, bcs: list) -> PETSc.Vec:
    """Assemble a vector form into ``vec`` with zero entries at the (homogeneous) Dirichlet
    dofs: a load vector, or a residual difference, on the free dofs only."""
    with vec.localForm() as loc:
        loc.set(0.0)
    fpetsc.assemble_vector(vec, form)
    vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fpetsc.set_bc(vec, bcs, scale=0.0)
    return vec


class MinDetF:
    """Smallest det F = det(I + grad u) over the quadrature points of every cell (all ranks),
    compiled once for a given u."""

    def __init__(self, u: fem.Function, degree: int, disp: Any = None) -> None:
        """``u`` the Newton unknown; ``disp`` its displacement (a UFL expression of u, e.g. the
        u-part of a mixed state), u itself by default."""
        mesh = u.function_space.mesh
        pts = quadrature_points(mesh, degree)
        self.expr = fem.Expression(ufl.det(ufl.Identity(3) + ufl.grad(u if disp is None else disp)), pts)
        self.cells = np.arange(mesh.topology.index_map(3).size_local, dtype=np.int32)
        self.comm = mesh.comm

    def values(self) -> np.ndarray:
        """det F at the quadrature points, one row per owned cell."""
        return self.expr.eval(self.cells)

    def __call__(self, u: fem.Function | None = None) -> float:
        vals = self.values()
        local = float(np.min(vals)) if vals.size else math.inf
        return self.comm.allreduce(local, op=MPI.MIN)


