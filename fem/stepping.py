"""The load stepping: one quasi-static driver for every scene.

``ramp`` drives a load parameter t from t_start to t_end with adaptive steps.  It grows the step
after easy solves and halves it after a failed one (no convergence, a non-finite residual,
det F <= 0 at a quadrature point).  After a failure it rebuilds the solver, and below dt_min
it stops with a report of the last converged load.  Unconverged states are never handed to the
callbacks.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

from .bordered import ArcLengthNewton
from .newton import NewtonSolver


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
    linear_iterations: int = 0  # Krylov iterations of the step's Newton solves (1 per solve with LU)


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


def _converged(steps: list[StepRecord], t: float, dt: float, res: Any, t0: float, jmin: float,
               on_converged: Callable[[float], dict[str, float]], progress: Callable[[str], None] | None,
               describe: Callable[[float], str], step_size: str) -> dict[str, float]:
    """Record a converged step (its QoIs from ``on_converged``) and say it; returns the QoIs."""
    values = on_converged(t)
    rec = StepRecord(len(steps) + 1, t, dt, res.iterations, res.residual_norm, time.perf_counter() - t0,
                     res.assemble_s, res.solve_s, values, jmin, getattr(res, "linear_iterations", 0))
    steps.append(rec)
    if progress:
        shown = ", ".join(f"{k}={v:.6g}" for k, v in values.items())
        progress(f"step {rec.step:3d}  {describe(t)}  {step_size}  newton={res.iterations:2d}  "
                 f"|R|={res.residual_norm:.2e}  {rec.wall_s:.2f}s  {shown}")
    return values


def _why(res: Any, jmin: float) -> str:
    """Why a step failed, and where (fem.locate) when the solve could say."""
    if res.converged:
        return f"det F = {jmin:.3g} <= 0 at a quadrature point"
    return f"{res.reason}; {res.where}" if getattr(res, "where", "") else res.reason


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
    predictor: str = "secant",
) -> RampResult:
    """Advance the load parameter from t_start to t_end (see module docstring).

    ``breakpoints`` are load parameters the ramp lands on exactly (kinks of a load path).
    The Newton initial guess (``predictor``): "secant", the linear extrapolation of the last two
    converged states (not across a breakpoint); "tangent", u_n - K^-1 R(u_n, t_new) with the
    last step's factorization (``NewtonSolver.tangent_predict``; the secant where there is
    none); "none", u_n.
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
        predicted = predictor == "tangent" and bool(steps) and solver.tangent_predict()
        if not predicted and t_prev is not None and predictor != "none":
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
            values = _converged(steps, t_new, t_new - t, res, t0, jmin, on_converged, progress, describe,
                                f"dt={t_new - t:.3g}")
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
        why = _why(res, jmin)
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


def arc_length(
    solver: ArcLengthNewton,
    lam_end: float,
    dt_initial: float,
    dt_min: float,
    dt_max: float,
    on_converged: Callable[[float], dict[str, float]] = lambda t: {},
    should_stop: Callable[[dict[str, float]], str | None] = lambda v: None,
    progress: Callable[[str], None] | None = None,
    min_jacobian: Callable[[], float] | None = None,
    easy_iterations: int = 5,
    describe: Callable[[float], str] = lambda t: f"t={t:.6g}",
    max_steps: int = 2000,
) -> RampResult:
    """Follow the path by arc length (``fem.bordered.ArcLengthNewton``) from lam = 0 until lam
    reaches lam_end, a stop criterion holds, or the step falls below dt_min.

    The step is an arc length ds = dt S, S = lam_end sqrt(2) |du_t| the length of the path if it
    were linear with the reference tangent du_t, so the fidelity's dt keeps its meaning (the
    fraction of the load path a step covers while the response is linear).  It grows by 1.5x
    after easy solves and halves after a failure.  A step whose predictor passes lam_end is
    replaced by a load-controlled Newton solve at lam_end from the tangent's interpolation, so
    the path ends exactly on its end load.  The records' t is lam, the load parameter reached.
    """
    u = solver.u
    S = lam_end * math.sqrt(2.0 * solver.start())
    if not (math.isfinite(S) and S > 0.0):
        return RampResult([], False, False, "arc length: the reference tangent has no load response (f = 0)",
                          0.0, 0, 0)
    dt = dt_initial
    steps: list[StepRecord] = []
    fails = total_its = 0
    comm = u.function_space.mesh.comm
    while len(steps) < max_steps:
        signum = comm.allreduce(INTERRUPT["signal"], op=MPI.MAX)
        if signum:
            msg = (f"interrupted by signal {signum} after {len(steps)} converged steps; last converged "
                   f"{describe(solver.lam_n)}")
            return RampResult(steps, False, False, msg, solver.lam_n, fails, total_its)
        t0 = time.perf_counter()
        lam_from = solver.lam_n
        solver.predict(dt * S)
        landing = solver.lam > lam_end
        if landing:  # the last step: load control onto lam_end, from the tangent's interpolation
            w = (lam_end - lam_from) / solver.dlam_p
            solver.u_n.copy(u.vector)
            u.vector.axpy(w, solver.du_p)
            u.x.scatter_forward()
            solver.lam = lam_end
            solver.set_load(lam_end)
            res = NewtonSolver.solve(solver)
        else:
            res = solver.solve()
        total_its += res.iterations
        jmin = (min_jacobian() if min_jacobian else 1.0) if res.converged else -math.inf
        if res.converged and jmin > 0.0:
            solver.accept()
            values = _converged(steps, solver.lam, solver.lam - lam_from, res, t0, jmin, on_converged, progress,
                                describe, f"ds={dt:.3g}")
            if landing:
                return RampResult(steps, True, False, "completed", solver.lam, fails, total_its)
            if res.iterations <= easy_iterations:
                dt = min(dt * 1.5, dt_max)
            reason = should_stop(values)
            if reason:
                return RampResult(steps, True, True, reason, solver.lam, fails, total_its)
            if solver.lam < 0.0:
                return RampResult(steps, False, False, f"arc length: the path returned below zero load "
                                  f"({describe(solver.lam)})", solver.lam, fails, total_its)
            continue
        fails += 1
        why = _why(res, jmin)
        if progress:
            progress(f"  arc-length step from {describe(lam_from)} failed ({why}, {res.iterations} its); "
                     "halving ds")
        solver.restore()
        dt *= 0.5
        if dt < dt_min:
            msg = (f"no convergence: the arc-length step from {describe(lam_from)} failed ({why}) with ds below "
                   f"dt_min={dt_min:g} of the reference arc length; last converged {describe(lam_from)}")
            return RampResult(steps, False, False, msg, lam_from, fails, total_its)
    return RampResult(steps, False, False, f"arc length: {max_steps} steps without reaching the end load; last "
                      f"converged {describe(solver.lam_n)}", solver.lam_n, fails, total_its)
