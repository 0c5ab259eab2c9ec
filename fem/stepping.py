"""The stepping: the continuation strategies as generators of converged states.

A strategy is an iterable (``LoadSteps``, ``ArcLengthSteps``): iterating it yields one
``StepRecord`` per converged step, after the state, the load and the step size have moved on
to it; when it is exhausted (or the consumer stops early), its ``result`` says how the path
ended.  The step size is a ``StepController``'s: it grows after easy solves and halves after a
failed one (no convergence, a non-finite residual, det F <= 0 at a quadrature point), and below
dt_min the path stops with a report of the last converged load.  After a failure the solver is
rebuilt.  Unconverged states are never yielded nor handed to the callbacks.  A scene's viscous
regularization (``fem.loads.ViscousStabilization``) is told each step's start and size, switched
on or doubled by a failure, relaxed by each converged step, and at breakpoints and the path's
end its state is settled without it where that converges.

``ramp`` and ``arc_length`` drive a strategy to its end (or to a scene's stop criterion): the
one loop every scene runs.  FElupe's ``Step.generate`` is the model.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator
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


def lagrange_weights(nodes: tuple[float, ...], t: float) -> list[float]:
    """The weights w_k of the polynomial through (nodes[k], f_k) at t: p(t) = sum_k w_k f_k, with
    w_k = prod_{j != k} (t - t_j) / (t_k - t_j) (distinct nodes)."""
    return [math.prod((t - b) / (a - b) for j, b in enumerate(nodes) if j != k) for k, a in enumerate(nodes)]


def snap_to_breakpoint(t: float, stops: list[float], span: float) -> float:
    """A step that ends within 1e-9 of the path of a breakpoint has landed on it: otherwise the
    next step would be of (near) zero length (measured: dt = 5.55e-17, a wasted solve, the
    predictor reset) and the predictor would extrapolate across the path's kink."""
    return next((b for b in stops if abs(b - t) <= 1e-9 * span), t)


@dataclass
class StepController:
    """The step size dt, as a fraction of the path (load stepping) or of the reference arc length:
    x``grow`` after a solve of at most ``easy_iterations`` Newton iterations (up to dt_max), halved
    after a failure; ``rejected`` is False once dt has fallen below dt_min."""

    dt: float
    dt_min: float
    dt_max: float
    easy_iterations: int = 5
    grow: float = 1.5

    def accepted(self, iterations: int) -> None:
        if iterations <= self.easy_iterations:
            self.dt = min(self.dt * self.grow, self.dt_max)

    def rejected(self) -> bool:
        self.dt *= 0.5
        return self.dt >= self.dt_min


class _Path:
    """What both strategies share: the records, the counters, the result once ended."""

    def __init__(self, control: StepController, on_converged: Callable[[float], dict[str, float]],
                 progress: Callable[[str], None] | None, min_jacobian: Callable[[], float] | None,
                 describe: Callable[[float], str]) -> None:
        self.control, self.on_converged, self.progress = control, on_converged, progress
        self.min_jacobian, self.describe = min_jacobian, describe
        self.steps: list[StepRecord] = []
        self.fails = self.total_its = 0
        self.done = False  # the last yielded step ended the path (no stop criterion applies to it)
        self.result: RampResult | None = None

    def _end(self, completed: bool, message: str, t: float, stopped_early: bool = False) -> None:
        self.done = True
        self.result = RampResult(self.steps, completed, stopped_early, message, t, self.fails, self.total_its)

    t: float  # the load parameter of the last converged state

    def stop(self, reason: str) -> RampResult:
        """End the path at the last yielded step, for the consumer's stop criterion ``reason``."""
        self._end(True, reason, self.t, stopped_early=True)
        assert self.result is not None
        return self.result

    def _retry(self, res: Any, jmin: float, said: str, step: str, size: str, restore: Callable[[], None],
               t: float, of: str = "", halve: bool = True) -> bool:
        """A failed step: count it, say it (``said``, e.g. "step to ..."), go back to the last
        converged state t (``restore``) and halve the step (``size``: "dt" or "ds", a fraction
        ``of`` what).  False, with the path ended, once it is below dt_min (``step``: the step that
        failed, e.g. "the step from ... to ...")."""
        self.fails += 1
        why = _why(res, jmin)
        if self.progress:
            self.progress(f"  {said} failed ({why}, {res.iterations} its); "
                          + (f"halving {size}" if halve else "again with viscosity"))
        restore()
        if not halve or self.control.rejected():
            return True
        self._end(False, f"no convergence: {step} failed ({why}) with {size} below dt_min={self.control.dt_min:g}"
                         f"{of}; last converged {self.describe(t)}", t)
        return False

    def _jmin(self, res: Any) -> float:
        return (self.min_jacobian() if self.min_jacobian else 1.0) if res.converged else -math.inf

    def _interrupted(self, comm: MPI.Comm, t: float) -> bool:
        signum = comm.allreduce(INTERRUPT["signal"], op=MPI.MAX)
        if signum:
            self._end(False, f"interrupted by signal {signum} after {len(self.steps)} converged steps; last "
                             f"converged {self.describe(t)}", t)
        return bool(signum)


class LoadSteps(_Path):
    """Load stepping: t from t_start to t_end, Newton at each prescribed load (see ``ramp``)."""

    def __init__(self, solver: NewtonSolver, set_load: Callable[[float], None], t_start: float, t_end: float,
                 control: StepController, on_converged: Callable[[float], dict[str, float]] = lambda t: {},
                 progress: Callable[[str], None] | None = None, min_jacobian: Callable[[], float] | None = None,
                 breakpoints: tuple[float, ...] = (), slack: object | None = None,
                 describe: Callable[[float], str] = lambda t: f"t={t:.6g}", predictor: str = "secant",
                 stabilization: Any | None = None, checkpoint: Callable[[LoadSteps], None] | None = None) -> None:
        super().__init__(control, on_converged, progress, min_jacobian, describe)
        self.solver, self.set_load, self.t_start, self.t_end = solver, set_load, t_start, t_end
        self.slack, self.predictor, self.stabilization = slack, predictor, stabilization
        self.stops = sorted(b for b in breakpoints if t_start < b < t_end)
        self.checkpoint = checkpoint  # called after every converged step (fem.checkpoint)
        # the last three converged states and their loads: the predictors' history
        u = solver.u
        self.u_n, self.u_nm1, self.u_nm2 = u.vector.copy(), u.vector.copy(), u.vector.copy()
        self.t, self.t_prev, self.t_prev2 = t_start, None, None

    HISTORY = ("u_n", "u_nm1", "u_nm2")  # the vectors a checkpoint keeps

    def snapshot(self) -> dict[str, Any]:
        """The path's scalars after its last converged step (the vectors are ``HISTORY``)."""
        return {"t": self.t, "t_prev": self.t_prev, "t_prev2": self.t_prev2, "dt": self.control.dt,
                "fails": self.fails, "total_its": self.total_its,
                "steps": [dataclasses.asdict(s) for s in self.steps]}

    def resume(self, snap: dict[str, Any]) -> None:
        """Continue from ``snapshot()``'s scalars; the caller has put the ``HISTORY`` vectors and
        u (= u_n) back.  The tangent predictor gets the tangent at u_n factored (the step that
        ended there left its own, one iterate earlier)."""
        self.t, self.t_prev, self.t_prev2 = snap["t"], snap["t_prev"], snap["t_prev2"]
        self.control.dt, self.fails, self.total_its = snap["dt"], snap["fails"], snap["total_its"]
        self.steps = [StepRecord(**s) for s in snap["steps"]]
        self.set_load(self.t)
        if self.predictor == "tangent" and self.steps:
            self.solver.prime()

    def __iter__(self) -> Iterator[StepRecord]:
        solver, u, ctl = self.solver, self.solver.u, self.control
        u_n, u_nm1, u_nm2 = self.u_n, self.u_nm1, self.u_nm2
        t, t_prev, t_prev2 = self.t, self.t_prev, self.t_prev2
        span, stops, t_end = self.t_end - self.t_start, self.stops, self.t_end
        comm = u.function_space.mesh.comm
        while t < t_end - 1e-12 * span:
            if self._interrupted(comm, t):
                return
            t_new = next_time(t, ctl.dt, span, t_end, stops)
            t0 = time.perf_counter()
            self.set_load(t_new)
            predicted = self.predictor == "tangent" and bool(self.steps) and solver.tangent_predict()
            if self.predictor == "quadratic" and t_prev2 is not None and t_prev is not None:
                # The parabola through the last three converged states, at t_new (Lagrange).
                u.vector.set(0.0)
                for wk, vk in zip(lagrange_weights((t_prev2, t_prev, t), t_new), (u_nm2, u_nm1, u_n)):
                    u.vector.axpy(wk, vk)
                u.x.scatter_forward()
                predicted = math.isfinite(solver.residual_norm())
                if not predicted:
                    u_n.copy(u.vector)
                    u.x.scatter_forward()
            if not predicted and t_prev is not None and self.predictor != "none":
                # Secant predictor u_n + (dt/dt_prev)(u_n - u_{n-1}).
                w = (t_new - t) / (t - t_prev)
                u_n.copy(u.vector)
                u.vector.axpy(w, u_n - u_nm1)
                u.x.scatter_forward()
                if not math.isfinite(solver.residual_norm()):
                    u_n.copy(u.vector)
                    u.x.scatter_forward()
            if self.stabilization is not None:
                self.stabilization.begin_step(u_n, t_new - t)
            res = solver.solve()
            if self.slack is not None and not self.steps and not res.converged:
                res = self._slack_continuation(res, u_n)
            self.total_its += res.iterations
            jmin = self._jmin(res)
            if res.converged and jmin > 0.0 and self.stabilization is not None and self.stabilization.eta > 0.0 \
                    and (t_new >= t_end or snap_to_breakpoint(t_new, stops, span) in stops):
                res, jmin = self._settle(res, jmin, t_new)
            if res.converged and jmin > 0.0:
                _converged(self.steps, t_new, t_new - t, res, t0, jmin, self.on_converged, self.progress,
                           self.describe, f"dt={t_new - t:.3g}")
                u_nm1.copy(u_nm2)
                u_n.copy(u_nm1)
                u.vector.copy(u_n)
                # The load path has a kink at a breakpoint: do not extrapolate across it.
                landed = snap_to_breakpoint(t_new, stops, span)
                t_prev2 = None if landed in stops else t_prev
                t_prev, t = (None if landed in stops else t), landed
                self.t, self.t_prev, self.t_prev2 = t, t_prev, t_prev2
                ctl.accepted(res.iterations)
                if self.stabilization is not None:
                    self.stabilization.relax()
                if self.checkpoint is not None:
                    self.checkpoint(self)
                yield self.steps[-1]  # the consumer's stop criterion applies to every step, the last too
                continue
            # a step that failed without viscosity is tried again at the same size with it
            halve = True
            if self.stabilization is not None:
                halve = self.stabilization.eta > 0.0
                self.stabilization.stiffen()

            def restore(t: float = t) -> None:
                u_n.copy(u.vector)
                u.x.scatter_forward()
                self.set_load(t)
                solver.reset()

            if not self._retry(res, jmin, f"step to {self.describe(t_new)}",
                               f"the step from {self.describe(t)} to {self.describe(t_new)}", "dt", restore, t,
                               halve=halve):
                return
        self._end(True, "completed", t)

    def _settle(self, res: Any, jmin: float, t: float) -> tuple[Any, float]:
        """At a breakpoint or the path's end, a state converged with viscosity: solve again at the
        same load without it.  If that converges, the state is an equilibrium of the elastic
        problem and replaces the viscous one (the viscosity is then off); otherwise the viscous
        state is kept, and its record says how much of the load the viscosity carries."""
        solver, u, stab = self.solver, self.solver.u, self.stabilization
        kept = u.vector.copy()
        stab.eta_over_dt.value = 0.0
        settled = solver.solve()
        self.total_its += settled.iterations
        jmin_s = self._jmin(settled)
        if settled.converged and jmin_s > 0.0:
            stab.eta = 0.0
            if self.progress:
                self.progress(f"  settled without viscosity at {self.describe(t)} ({settled.iterations} its)")
            kept.destroy()
            return dataclasses.replace(settled, iterations=res.iterations + settled.iterations), jmin_s
        kept.copy(u.vector)
        u.x.scatter_forward()
        kept.destroy()
        solver.reset()
        stab.restore_rate()
        if self.progress:
            self.progress(f"  no equilibrium without viscosity at {self.describe(t)} ({_why(settled, jmin_s)}); "
                          "the viscous state is kept")
        return res, jmin

    def _slack_continuation(self, res: Any, u_n: Any) -> Any:
        """Retry the first step as a continuation in the slack threads' stiffness (see ``ramp``)."""
        solver, u = self.solver, self.solver.u
        its = res.iterations
        u_n.copy(u.vector)
        u.x.scatter_forward()
        solver.reset()
        for value in SLACK_CONTINUATION:  # ends at 0: the recorded state is tension-only
            self.slack.value = value
            res = solver.solve()
            its += res.iterations
            if not res.converged:
                break
        self.slack.value = 0.0
        return dataclasses.replace(res, iterations=its)


class ArcLengthSteps(_Path):
    """Arc-length continuation from lam = 0 to lam_end (see ``arc_length``)."""

    def __init__(self, solver: ArcLengthNewton, lam_end: float, control: StepController,
                 on_converged: Callable[[float], dict[str, float]] = lambda t: {},
                 progress: Callable[[str], None] | None = None, min_jacobian: Callable[[], float] | None = None,
                 describe: Callable[[float], str] = lambda t: f"t={t:.6g}", max_steps: int = 2000) -> None:
        super().__init__(control, on_converged, progress, min_jacobian, describe)
        self.solver, self.lam_end, self.max_steps = solver, lam_end, max_steps

    @property
    def t(self) -> float:
        return self.solver.lam

    def __iter__(self) -> Iterator[StepRecord]:
        solver, u, ctl, lam_end, describe = self.solver, self.solver.u, self.control, self.lam_end, self.describe
        S = lam_end * math.sqrt(2.0 * solver.start())
        if not (math.isfinite(S) and S > 0.0):
            self._end(False, "arc length: the reference tangent has no load response (f = 0)", 0.0)
            return
        comm = u.function_space.mesh.comm
        while len(self.steps) < self.max_steps:
            if self._interrupted(comm, solver.lam_n):
                return
            t0 = time.perf_counter()
            lam_from = solver.lam_n
            solver.predict(ctl.dt * S)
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
            self.total_its += res.iterations
            jmin = self._jmin(res)
            if res.converged and jmin > 0.0:
                solver.accept()
                _converged(self.steps, solver.lam, solver.lam - lam_from, res, t0, jmin, self.on_converged,
                           self.progress, describe, f"ds={ctl.dt:.3g}")
                if landing:
                    self._end(True, "completed", solver.lam)
                    yield self.steps[-1]
                    return
                ctl.accepted(res.iterations)
                yield self.steps[-1]
                if solver.lam < 0.0:
                    self._end(False, f"arc length: the path returned below zero load ({describe(solver.lam)})",
                              solver.lam)
                    return
                continue
            if not self._retry(res, jmin, f"arc-length step from {describe(lam_from)}",
                               f"the arc-length step from {describe(lam_from)}", "ds", solver.restore, lam_from,
                               of=" of the reference arc length"):
                return
        self._end(False, f"arc length: {self.max_steps} steps without reaching the end load; last converged "
                         f"{describe(solver.lam_n)}", solver.lam_n)


def drive(path: LoadSteps | ArcLengthSteps, should_stop: Callable[[dict[str, float]], str | None]) -> RampResult:
    """Run a strategy to its end, or to the first converged step where ``should_stop`` names a
    reason."""
    for rec in path:
        if path.done:
            continue
        reason = should_stop(rec.values)
        if reason:
            return path.stop(reason)
    assert path.result is not None
    return path.result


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
    stabilization: Any | None = None,
    checkpoint: Callable[[LoadSteps], None] | None = None,
    resume: Callable[[LoadSteps], None] | None = None,
) -> RampResult:
    """Advance the load parameter from t_start to t_end by ``LoadSteps`` (module docstring).

    ``breakpoints`` are load parameters the ramp lands on exactly (kinks of a load path).
    The Newton initial guess (``predictor``): "secant", the linear extrapolation of the last two
    converged states (not across a breakpoint); "quadratic", the parabola through the last three
    (``lagrange_weights``; the secant until there are three, and again after a breakpoint);
    "tangent", u_n - K^-1 R(u_n, t_new) with the
    last step's factorization (``NewtonSolver.tangent_predict``; the secant where there is
    none); "none", u_n.
    ``slack`` (the Mechanics' fem.Constant, or None): if the first step fails from the reference
    state, it is retried (before any cut) as a continuation in the stiffness of slack tension-only threads,
    ``SLACK_CONTINUATION`` = 1, 0.1, 0.01, 0, each stage from the previous one: at slack = 1 there
    is no active set to switch from the reference state, where every thread sits on its kink,
    and each stage shrinks the jump of the tangent the next one crosses.  Only the last,
    tension-only solution is recorded.  ``describe(t)`` says what t is in the scene's units
    (a pressure, a time) for progress lines and messages.
    ``stabilization`` (fem.loads.ViscousStabilization, or None): told the converged state and dt
    before each solve, stiffened after each failure (beside the halved step) and relaxed after
    each converged step.
    ``checkpoint(path)`` is called after every converged step, and ``resume(path)`` once before
    the first (``fem.checkpoint``: it puts a saved path's vectors back and calls
    ``LoadSteps.resume``).
    """
    path = LoadSteps(solver, set_load, t_start, t_end, StepController(dt_initial, dt_min, dt_max, easy_iterations),
                     on_converged, progress, min_jacobian, breakpoints, slack, describe, predictor, stabilization,
                     checkpoint)
    if resume is not None:
        resume(path)
    return drive(path, should_stop)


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
    """Follow the path by arc length (``ArcLengthSteps`` on ``fem.bordered.ArcLengthNewton``) from
    lam = 0 until lam reaches lam_end, a stop criterion holds, or the step falls below dt_min.

    The step is an arc length ds = dt S, S = lam_end sqrt(2) |du_t| the length of the path if it
    were linear with the reference tangent du_t, so the fidelity's dt keeps its meaning (the
    fraction of the load path a step covers while the response is linear).  It grows by 1.5x
    after easy solves and halves after a failure.  A step whose predictor passes lam_end is
    replaced by a load-controlled Newton solve at lam_end from the tangent's interpolation, so
    the path ends exactly on its end load.  The records' t is lam, the load parameter reached.
    """
    path = ArcLengthSteps(solver, lam_end, StepController(dt_initial, dt_min, dt_max, easy_iterations),
                          on_converged, progress, min_jacobian, describe, max_steps)
    return drive(path, should_stop)
