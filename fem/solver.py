"""One quasi-static nonlinear solver for every scene.

``NewtonSolver`` wraps PETSc SNES (Newton; full steps unless the scene names a line search,
trial updates halved until det F > 0, a divergence test that fails a step as soon as the
residual grows past its first two values, optional chord iterations) around the residual
and tangent forms of a problem.  ``ramp`` drives a load parameter t from
t_start to t_end with adaptive steps: it grows the step after easy solves, halves it
after a failed one (no convergence, non-finite residual, det F <= 0 at a quadrature
point), rebuilds the solver after a failure, and stops below dt_min with a report of the
last converged load.  Unconverged states are never handed to the callbacks.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import basix
import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from scenes import SolverSpec

from .errors import SceneError

_SOLVER_COUNT = [0]


def base_petsc_options(spec: SolverSpec) -> dict[str, Any]:
    """The deliberate defaults; the scene's [solver.petsc] table overrides any of them."""
    opts: dict[str, Any] = {
        "snes_type": "newtonls",
        # Full Newton steps by default ("basic"): on nearly incompressible solids a merit
        # function ||R|| rejects good steps (the volumetric residual of a linearized step is
        # O(kappa eps^2)), and measured on the tube, bt needed 17 iterations where basic
        # needed 4.  Inverted trial iterates are removed before any line search by the
        # domain pre-check of NewtonSolver (step halving until det F > 0 everywhere).
        "snes_linesearch_type": spec.line_search,
        "snes_linesearch_maxstep": 1e8,
        "snes_rtol": spec.rtol,
        "snes_atol": spec.atol,
        # Convergence is judged on the residual only: a small update with a large residual
        # (a stalled line search) must not count as converged.
        "snes_stol": 0.0,
        "snes_max_it": spec.max_it,
        # Divergence is judged by NewtonSolver._converged (growth past the first two residuals).
        "snes_divergence_tolerance": -1,
        "snes_max_fail": 0,
    }
    if spec.linear == "mumps":
        opts.update({"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                     # Extra MUMPS workspace (percent): large 3D P2 factors overflow the default estimate.
                     "mat_mumps_icntl_14": 80})
    else:
        # The follower-pressure tangent is not symmetric: GMRES, not CG.  GAMG uses the
        # rigid-body near-nullspace attached to the matrix.
        opts.update({"ksp_type": "gmres", "ksp_rtol": 1e-10, "ksp_max_it": 500, "pc_type": "gamg",
                     "pc_gamg_type": "agg", "mg_levels_ksp_type": "chebyshev", "mg_levels_pc_type": "jacobi"})
    opts.update(spec.petsc)
    return opts


def unused_petsc_options(prefix: str, keys: list[str]) -> list[str]:
    """The keys (without prefix) whose ``prefix + key`` PETSc has not read from the options
    database.  petsc4py 3.18 does not expose PetscOptionsUsed, so it is called from libpetsc
    (the library petsc4py itself loaded); [] if that library cannot be queried."""
    used = _options_used()
    if used is None or not keys:
        return []
    import ctypes

    out = []
    for k in keys:
        flag = ctypes.c_int(0)
        if used(None, (prefix + k).encode(), ctypes.byref(flag)) == 0 and not flag.value:
            out.append(k)
    return out


@functools.cache
def _options_used() -> Callable | None:
    import ctypes

    major, minor, _ = PETSc.Sys.getVersion()
    try:
        lib = ctypes.CDLL(f"libpetsc_real.so.{major}.{minor}")
    except OSError:
        return None
    f = lib.PetscOptionsUsed
    f.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    return f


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


@dataclass
class NewtonResult:
    converged: bool
    iterations: int
    residual_norm: float
    reason: str
    linear_iterations: int = 0
    assemble_s: float = 0.0
    solve_s: float = 0.0


class NewtonSolver:
    """SNES on the forms (R, dR/du) of u with homogeneous or fixed Dirichlet conditions."""

    def __init__(self, R: ufl.Form, dR: ufl.Form, u: fem.Function, bcs: list, spec: SolverSpec,
                 jit_params: dict | None = None, min_jacobian: Callable[[fem.Function], float] | None = None,
                 ) -> None:
        self.u, self.bcs, self.spec = u, bcs, spec
        self.min_jacobian = min_jacobian
        self.cuts = 0
        self.comm = u.function_space.mesh.comm
        self.R = fem.form(R, jit_params=jit_params or {})
        self.dR = fem.form(dR, jit_params=jit_params or {})
        self.A = fpetsc.create_matrix(self.dR)
        self.b = fpetsc.create_vector(self.R)
        self.x = self.u.vector.copy()
        if spec.linear == "gamg":
            self.A.setNearNullSpace(rigid_body_modes(u.function_space))
        self.timers = {"assemble_s": 0.0}
        self._history: list[float] = []  # ||R_k|| of the current solve
        self.reused = 0  # chord iterations (factorization reused), over the solver's life
        self.snes: PETSc.SNES | None = None
        self._later_checked = False  # MUMPS / multigrid / viewer keys: checked once, after the first solve
        self.reset()

    def reset(self) -> None:
        """A fresh SNES/KSP: after a failed step the factorization may hold garbage."""
        if self.snes is not None:
            self.snes.destroy()
        _SOLVER_COUNT[0] += 1
        # An explicit prefix: without one, options set for "the" solver are silently ignored.
        prefix = f"spa{_SOLVER_COUNT[0]}_"
        opts = PETSc.Options()
        options = base_petsc_options(self.spec)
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
        if ksp.getType() == "preonly" and ksp.getPC().getType() not in ("lu", "cholesky"):
            # one application of an iterative preconditioner is not a linear solve: Newton
            # would fail at the first step with a useless update
            raise SceneError(f"scene.solver.petsc / --petsc pc_type={ksp.getPC().getType()}: with ksp_type=preonly "
                             "the preconditioner is the whole linear solve and must factorize (lu, cholesky); "
                             "give a Krylov method too, e.g. ksp_type=gmres")
        # Options of the scene or --petsc that no SNES/KSP/PC read at setup are unknown keys
        # (typos); MUMPS (mat_), multigrid levels (mg_) and viewers (_view) read theirs later.
        later = [k for k in self.spec.petsc if k.startswith(("mat_", "mg_")) or k.endswith("_view")]
        unread = unused_petsc_options(prefix, [k for k in self.spec.petsc if k not in later])
        if unread:
            raise SceneError(f"scene.solver.petsc / --petsc {unread[0]}: not an option this solver reads "
                             f"(SNES {snes.getType()}, KSP {ksp.getType()}, PC {ksp.getPC().getType()})")
        self._later_options = [] if self._later_checked else later
        self._pending_options = [prefix + k for k in options]
        self.snes = snes
        self.prefix = prefix

    def _release_options(self) -> None:
        """The options database holds at most 512 entries.  Ours are read by SNES/KSP/PC at
        setFromOptions and by MUMPS at its first factorization, so after the first solve of a
        fresh SNES they can go."""
        opts = PETSc.Options()
        if self._pending_options and self._later_options:
            for k in unused_petsc_options(self.prefix, self._later_options):
                if self.comm.rank == 0:
                    print(f"warning: scene.solver.petsc / --petsc {k}: PETSc did not read it in the first solve "
                          "(an unknown key?)", flush=True)
            self._later_options, self._later_checked = [], True
        for key in self._pending_options:
            opts.delValue(key)
        self._pending_options = []

    def options(self) -> dict[str, Any]:
        return base_petsc_options(self.spec)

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
            y.scale(0.5)
            self.cuts += 1
            changed = True
        self._sync(x)
        return changed

    def _sync(self, x: PETSc.Vec) -> None:
        x.copy(self.u.vector)
        self.u.x.scatter_forward()

    def _residual(self, snes: PETSc.SNES, x: PETSc.Vec, b: PETSc.Vec) -> None:
        t0 = time.perf_counter()
        self._sync(x)
        with b.localForm() as bl:
            bl.set(0.0)
        fpetsc.assemble_vector(b, self.R)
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
        A.zeroEntries()
        fpetsc.assemble_matrix(A, self.dR, self.bcs)
        A.assemble()
        self.timers["assemble_s"] += time.perf_counter() - t0

    def residual_norm(self) -> float:
        """||R(u)|| at the current u (inf if not finite)."""
        self.u.vector.copy(self.x)
        self._residual(self.snes, self.x, self.b)
        n = self.b.norm()
        return n if math.isfinite(n) else math.inf

    def solve(self) -> NewtonResult:
        assert self.snes is not None
        self.timers["assemble_s"] = 0.0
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
        return NewtonResult(ok, its, fnorm if math.isfinite(fnorm) else math.inf, _reason(reason),
                            self.snes.getLinearSolveIterations(), self.timers["assemble_s"],
                            wall - self.timers["assemble_s"])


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


def _reason(code: int) -> str:
    names = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if isinstance(v, int)}
    return names.get(code, str(code)).lower()


class MinDetF:
    """Smallest det F = det(I + grad u) over the quadrature points of every cell (all ranks),
    compiled once for a given u."""

    def __init__(self, u: fem.Function, degree: int) -> None:
        mesh = u.function_space.mesh
        pts, _ = basix.make_quadrature(basix.CellType.tetrahedron, degree)
        self.expr = fem.Expression(ufl.det(ufl.Identity(3) + ufl.grad(u)), pts)
        self.cells = np.arange(mesh.topology.index_map(3).size_local, dtype=np.int32)
        self.comm = mesh.comm

    def __call__(self, u: fem.Function | None = None) -> float:
        vals = self.expr.eval(self.cells)
        local = float(np.min(vals)) if vals.size else math.inf
        return self.comm.allreduce(local, op=MPI.MIN)


@dataclass
class StepRecord:
    step: int
    t: float
    dt: float
    newton_iterations: int
    residual_norm: float
    wall_s: float
    assemble_s: float
    solve_s: float
    values: dict[str, float] = field(default_factory=dict)
    min_detF: float = 1.0


@dataclass
class RampResult:
    steps: list[StepRecord]
    completed: bool
    stopped_early: bool
    message: str
    t_reached: float
    failed_attempts: int
    total_newton_iterations: int


SLACK_CONTINUATION = (1.0, 0.1, 0.01, 0.0)
# The signal that asked the run to stop (set by the CLI's SIGINT / SIGTERM handlers): the ramp
# ends after the step under way, as an incomplete run that keeps its converged steps.
INTERRUPT: dict[str, int] = {"signal": 0}


def next_time(t: float, dt: float, span: float, t_end: float, stops: list[float]) -> float:
    """The end of the next step from t: dt (a fraction of the path) later, but never past the
    next breakpoint or t_end; a remainder below 1e-9 of the path is taken along."""
    t_new = min(t + dt * span, t_end)
    for b in stops:
        if t < b < t_new - 1e-12 * span:
            t_new = b
    return t_end if t_end - t_new < 1e-9 * span else t_new


def snap_to_breakpoint(t: float, stops: list[float], span: float) -> float:
    """A step that ends within 1e-9 of the path of a breakpoint has landed on it: otherwise the
    next step would be of (near) zero length (measured: dt = 5.55e-17, a wasted solve, the
    predictor reset) and the predictor would extrapolate across the path's kink."""
    return next((b for b in stops if abs(b - t) <= 1e-9 * span), t)


def ramp(
    solver: NewtonSolver,
    set_load: Callable[[float], None],
    t_start: float,
    t_end: float,
    dt_initial: float,
    dt_min: float,
    dt_max: float,
    on_converged: Callable[[float], dict[str, float]] = lambda t: {},
    should_stop: Callable[[dict[str, float]], str | None] = lambda v: None,
    progress: Callable[[str], None] | None = None,
    min_jacobian: Callable[[], float] | None = None,
    easy_iterations: int = 5,
    breakpoints: tuple[float, ...] = (),
    slack: object | None = None,
    describe: Callable[[float], str] = lambda t: f"t={t:.6g}",
) -> RampResult:
    """Advance the load parameter from t_start to t_end (see module docstring).

    ``breakpoints`` are load parameters the ramp lands on exactly (kinks of a load path).
    A linear extrapolation of the last two converged states is the Newton initial guess.
    ``slack`` (the Mechanics' fem.Constant, or None): if the first step fails from the reference
    state, it is retried (before any cut) as a continuation in the stiffness of slack tension-only threads,
    ``SLACK_CONTINUATION`` = 1, 0.1, 0.01, 0, each stage from the previous one: at slack = 1 there
    is no active set to switch from the reference state, where every thread sits on its kink,
    and each stage shrinks the jump of the tangent the next one crosses.  Only the last,
    tension-only solution is recorded.  ``describe(t)`` says what t is in the scene's units
    (a pressure, a time) for progress lines and messages.
    """
    u = solver.u
    u_n = u.vector.copy()
    u_nm1 = u.vector.copy()
    t, t_prev, dt = t_start, None, dt_initial
    span = t_end - t_start
    steps: list[StepRecord] = []
    fails = 0
    total_its = 0
    stops = sorted(b for b in breakpoints if t_start < b < t_end)
    comm = u.function_space.mesh.comm
    while t < t_end - 1e-12 * span:
        signum = comm.allreduce(INTERRUPT["signal"], op=MPI.MAX)
        if signum:
            msg = f"interrupted by signal {signum} after {len(steps)} converged steps; last converged {describe(t)}"
            return RampResult(steps, False, False, msg, t, fails, total_its)
        t_new = next_time(t, dt, span, t_end, stops)
        t0 = time.perf_counter()
        set_load(t_new)
        if t_prev is not None:
            # Secant predictor u_n + (dt/dt_prev)(u_n - u_{n-1}).
            w = (t_new - t) / (t - t_prev)
            u_n.copy(u.vector)
            u.vector.axpy(w, u_n - u_nm1)
            u.x.scatter_forward()
            if not math.isfinite(solver.residual_norm()):
                u_n.copy(u.vector)
                u.x.scatter_forward()
        res = solver.solve()
        if slack is not None and not steps and not res.converged:
            # Retry the first step as a continuation in the slack threads' stiffness.
            its = res.iterations
            u_n.copy(u.vector)
            u.x.scatter_forward()
            solver.reset()
            for value in SLACK_CONTINUATION:  # ends at 0: the recorded state is tension-only
                slack.value = value
                res = solver.solve()
                its += res.iterations
                if not res.converged:
                    break
            slack.value = 0.0
            res = dataclasses.replace(res, iterations=its)
        total_its += res.iterations
        jmin = (min_jacobian() if min_jacobian else 1.0) if res.converged else -math.inf
        if res.converged and jmin > 0.0:
            values = on_converged(t_new)
            rec = StepRecord(len(steps) + 1, t_new, t_new - t, res.iterations, res.residual_norm,
                             time.perf_counter() - t0, res.assemble_s, res.solve_s, values, jmin)
            steps.append(rec)
            if progress:
                shown = ", ".join(f"{k}={v:.6g}" for k, v in values.items())
                progress(f"step {rec.step:3d}  {describe(t_new)}  dt={rec.dt:.3g}  newton={res.iterations:2d}  "
                         f"|R|={res.residual_norm:.2e}  {rec.wall_s:.2f}s  {shown}")
            u_n.copy(u_nm1)
            u.vector.copy(u_n)
            # The load path has a kink at a breakpoint: do not extrapolate across it.
            landed = snap_to_breakpoint(t_new, stops, span)
            t_prev, t = (None if landed in stops else t), landed
            if res.iterations <= easy_iterations:
                dt = min(dt * 1.5, dt_max)
            reason = should_stop(values)
            if reason:
                return RampResult(steps, True, True, reason, t, fails, total_its)
            continue
        fails += 1
        why = res.reason if not res.converged else f"det F = {jmin:.3g} <= 0 at a quadrature point"
        if progress:
            progress(f"  step to {describe(t_new)} failed ({why}, {res.iterations} its); halving dt")
        u_n.copy(u.vector)
        u.x.scatter_forward()
        set_load(t)
        solver.reset()
        dt *= 0.5
        if dt < dt_min:
            msg = (f"no convergence: the step from {describe(t)} to {describe(t_new)} failed ({why}) with dt "
                   f"below dt_min={dt_min:g}; last converged {describe(t)}")
            return RampResult(steps, False, False, msg, t, fails, total_its)
    return RampResult(steps, True, False, "completed", t, fails, total_its)
