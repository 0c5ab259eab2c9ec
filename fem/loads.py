"""The loads of a scene, one object per term of the residual.

The residual is the internal virtual work plus one term per load,

    R(u; v, t) = dPi_int(u; v) + sum_k R_k(u; v, t),

and every load k says two things about its term:

* ``set_load(t)``: its parameter at the load path's t (a pressure, a target volume, a
  gravity factor);
* ``load_vector``: the UFL form of dR_k/dt at the current state, or None when its term does not
  depend on t.  Every term here is linear in its parameter s_k(t), so dR_k/dt = s_k'(t) dR_k/ds_k,
  with s_k' the slope of its path ahead of t (the derivative from the right at a kink, where
  a forward difference would land).

``LoadSet`` sums them.  A bordered solve (``fem.bordered``) takes ``LoadSet.load_vector`` as the
right-hand side of its load parameter: arc length follows t, whichever loads it drives (a
pressure path, a gravity ramp), and a volume-controlled cavity takes its own pressure's dR/dp.
Units: mm, N, MPa; t is the path's own parameter (a load parameter or the cycle's time).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import dolfinx.fem.petsc  # noqa: F401  (fem.petsc)
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from scenes import PRESSURE_UNITS_TO_MPA


def deformed_area_normal(F, N):
    """Nanson's formula: n da = J F^-T N dA, the deformed area-weighted normal."""
    return ufl.det(F) * ufl.inv(F).T * N


def follower_pressure(p, F, N, v, ds):
    """Virtual work of a pressure p that follows the deformed surface: p J F^-T N . v."""
    return p * ufl.dot(deformed_area_normal(F, N), v) * ds


def cavity_volume_form(u, F, N, ds, axes: tuple[int, ...] = (0, 1, 2)):
    """Enclosed volume of the cavity a wall surface bounds (divergence theorem on the cavity):
    V = (1/d) int x . n_c da, with n_c = -n the cavity's outward normal, x = X + u and
    n da = J F^-T N dA.  Symmetry planes through the origin contribute x . n = 0, so a cut
    cavity needs no closing faces; d = len(axes) components of x are summed."""
    x = ufl.SpatialCoordinate(u.function_space.mesh) + u
    n = deformed_area_normal(F, N)
    return -sum(x[i] * n[i] for i in axes) / len(axes) * ds


def path_slope(pts: tuple[tuple[float, float], ...], t: float) -> float:
    """d/dt of the piecewise-linear [[t, value], ...] from the right of t (0 outside the path;
    at a breakpoint, the segment that starts there)."""
    for (t0, v0), (t1, v1) in zip(pts, pts[1:]):
        if t0 <= t < t1:
            return (v1 - v0) / (t1 - t0)
    return 0.0


class Load(Protocol):
    """One term of the residual driven by the path parameter t."""

    name: str

    def set_load(self, t: float) -> None: ...

    @property
    def load_vector(self) -> Any: ...  # the UFL form of dR/dt, or None


@dataclass
class FollowerPressure:
    """Air pressure p(t) on the walls of a cavity, following the deformed surface:
    R_p = p J F^-T N . v dA, so dR_p/dt = p'(t) J F^-T N . v dA.  ``p`` and ``rate`` (MPa, MPa per
    unit t) are the Constants its two forms read."""

    name: str
    spec: Any  # scenes.PressureSpec with control = "pressure"
    p: fem.Constant
    rate: fem.Constant
    residual: ufl.Form
    load_vector: ufl.Form

    @classmethod
    def on(cls, mesh, name: str, spec: Any, p: fem.Constant, F, N, v, walls) -> FollowerPressure:
        rate = fem.Constant(mesh, PETSc.ScalarType(0.0))
        return cls(name, spec, p, rate, follower_pressure(p, F, N, v, walls), follower_pressure(rate, F, N, v, walls))

    def set_load(self, t: float) -> None:
        self.p.value = self.spec.value_MPa(t)
        self.rate.value = path_slope(self.spec.path, t) * PRESSURE_UNITS_TO_MPA[self.spec.unit]


@dataclass
class VolumeControl:
    """The volume-controlled cavity: its pressure p (MPa, a global unknown, held in a Constant
    that the residual already uses), the load vector dR/dp, the volume and its derivative.
    As a load, ``set_load(t)`` sets the target volume; its residual term p J F^-T N . v does
    not depend on t at fixed p (t enters through the constraint V(u) = V*(t)), so its
    ``load_vector`` is None."""

    p: fem.Constant
    spec: Any
    dR_dp: Any  # the compiled unit-pressure follower load
    volume: Any
    dvolume: Any
    V0_mm3: float = 0.0  # model cavity at u = 0
    target_mm3: float = 0.0
    name: str = "cavity"
    load_vector: None = None

    def set_target(self, t: float) -> None:
        self.target_mm3 = self.V0_mm3 + self.spec.added_volume_mm3(t) / self.spec.volume_scale

    set_load = set_target

    def measure_reference(self, comm: MPI.Comm) -> None:
        """V0 = the cavity of the reference geometry (again after an imperfection moved it), target t = 0."""
        self.V0_mm3 = comm.allreduce(fem.assemble_scalar(self.volume), op=MPI.SUM)
        self.set_target(0.0)


@dataclass
class Gravity:
    """The body force rho g of every region with a density, times a factor s(t):
    R_g = -s(t) rho g . v dX.  The factor is 1 at every t when the scene has air pressure too
    (the device hangs in its own weight from the start); when gravity is the scene's only load,
    it ramps, s = t / t_end, so the steps and the arc length have a load to follow."""

    factor: fem.Constant
    rate: fem.Constant
    residual: ufl.Form
    ramp_vector: ufl.Form  # -s'(t) rho g . v dX
    t_end: float
    ramped: bool
    name: str = "gravity"

    @classmethod
    def on(cls, mesh, body: list[tuple[Any, ufl.Measure]], v, t_end: float, ramped: bool) -> Gravity:
        """``body``: (b = rho g in N/mm^3, the region's measure) per region with a density."""
        factor = fem.Constant(mesh, PETSc.ScalarType(0.0 if ramped else 1.0))  # its value at t = 0
        rate = fem.Constant(mesh, PETSc.ScalarType(1.0 / t_end if ramped else 0.0))

        def weight(s):
            terms = [-s * ufl.dot(b, v) * dx for b, dx in body]
            return sum(terms[1:], terms[0])

        return cls(factor, rate, weight(factor), weight(rate), t_end, ramped)

    def set_load(self, t: float) -> None:
        if self.ramped:
            self.factor.value = min(max(t / self.t_end, 0.0), 1.0)
            self.rate.value = 1.0 / self.t_end if 0.0 <= t < self.t_end else 0.0
        else:
            self.factor.value, self.rate.value = 1.0, 0.0

    @property
    def load_vector(self) -> ufl.Form | None:
        return self.ramp_vector if self.ramped else None


@dataclass
class Contact:
    """Penalty contact with a rigid plane x_axis = plane(t): penetration g = x_axis - plane(t),
    residual R_c = k <g>_+ v_axis dA.  A plate that moves towards the body by d(t)
    (``ContactSpec.travel_mm``) has plane(t) = plane0 - d(t), so it is a load of the path:
    dR_c/dt = k H(g) d'(t) v_axis dA (exact: R_c is linear in the plane's position where the
    active set does not change).  A plane that stays has no parameter (``load_vector`` None)."""

    spec: Any
    axis: int
    plane0: float  # the plane at t = 0
    plane: fem.Constant  # the plane at the path's t
    rate: fem.Constant  # d'(t)
    penetration: Any
    residual: ufl.Form  # k <g>_+ v_axis dA
    pressure: Any  # k <g>_+, the penalty traction per reference area (MPa)
    ds: ufl.Measure
    deformed_area: Any  # |J F^-T N|, da / dA
    travel_vector: Any  # k H(g) d'(t) v_axis dA
    name: str = "contact"

    def set_load(self, t: float) -> None:
        if self.spec.travel_mm:
            self.plane.value = self.plane0 - self.spec.travel(t)
            self.rate.value = path_slope(self.spec.travel_mm, t)

    @property
    def load_vector(self) -> ufl.Form | None:
        return self.travel_vector if self.spec.travel_mm else None


@dataclass
class ViscousStabilization:
    """Adaptive viscous regularization of load stepping: a Kelvin-Voigt viscosity eta beside the
    elastic energy, as in the viscous regularization of softening materials (Needleman 1988) and
    the kind of Abaqus's *STATIC, STABILIZE.  Each step from the converged state u_n over dt adds
    the incremental dissipation potential

        D(u) = eta / (2 dt) int |E(u) - E(u_n)|^2 dX,    E = (F^T F - I) / 2,

    whose variation R_v = (eta / dt) int (E - E_n) : sym(F^T grad v) dX joins the residual: the
    viscous stress eta dE/dt of a Kelvin-Voigt solid.  It is objective (a rigid rotation does not
    change E), and it stiffens the tangent by (eta / dt) on every strain mode: a material that
    loses stability (a tangent modulus -|E_t| on strains of any wavelength) has a positive
    definite incremental problem once eta / dt > |E_t|, so Newton converges and the path moves
    through the unstable band as the viscous solid would.  eta is 0 until a step fails; a step
    that failed without viscosity is tried again at the same size with eta0, and one that failed
    with it halves while eta doubles (eta / dt quadruples); each converged step halves eta, to 0
    below eta0 / 1000.  A state with eta = 0 is an equilibrium (fem.stepping settles a viscous
    state at a breakpoint or the path's end without viscosity where that converges).

    Reported per converged step (``measure``): eta, the viscous force as a fraction of the applied
    load (Euclidean norms of the assembled vectors, Dirichlet rows zeroed), and the energy the
    viscosity has dissipated, the sum over steps of (eta / dt) int |E - E_n|^2 dX, in mJ (N mm)."""

    eta0: float  # MPa s (s: the path's time unit)
    eta_over_dt: fem.Constant  # MPa
    u_prev: fem.Function
    residual: ufl.Form
    force: Any  # the compiled residual
    applied: Any  # the compiled sum of the applied loads' terms
    work: Any  # the compiled (eta / dt) int |E - E_n|^2 dX
    eta: float = 0.0
    dt: float = 0.0  # the step under way
    dissipated_mJ: float = 0.0
    name: str = "stabilization"
    load_vector: None = None

    @classmethod
    def on(cls, eta0: float, u, v, dx: ufl.Measure, applied: ufl.Form) -> ViscousStabilization:
        mesh = u.function_space.mesh
        eta_over_dt = fem.Constant(mesh, PETSc.ScalarType(0.0))
        u_prev = fem.Function(u.function_space, name="stabilization_reference")

        def green(w):
            F = ufl.Identity(3) + ufl.grad(w)
            return 0.5 * (F.T * F - ufl.Identity(3))

        dE = green(u) - green(u_prev)
        residual = ufl.derivative(0.5 * eta_over_dt * ufl.inner(dE, dE) * dx, u, v)
        work = eta_over_dt * ufl.inner(dE, dE) * dx
        return cls(eta0, eta_over_dt, u_prev, residual, fem.form(residual), fem.form(applied), fem.form(work))

    def set_load(self, t: float) -> None:
        pass

    def begin_step(self, u_n: PETSc.Vec, dt: float) -> None:
        """The step from the converged state u_n over dt (> 0) of the path's time."""
        u_n.copy(self.u_prev.vector)
        self.u_prev.x.scatter_forward()
        self.dt = dt
        self.restore_rate()

    def restore_rate(self) -> None:
        """eta / dt of the step under way (after a solve without the viscosity)."""
        self.eta_over_dt.value = self.eta / self.dt if self.dt > 0.0 else 0.0

    def stiffen(self) -> None:
        """After a failed step: switch the viscosity on, or double it."""
        self.eta = max(2.0 * self.eta, self.eta0)

    def relax(self) -> None:
        """After a converged step: halve the viscosity, and end it below eta0 / 1000."""
        self.eta = 0.5 * self.eta if self.eta > 1e-3 * self.eta0 else 0.0

    def measure(self, bcs: list) -> dict[str, float]:
        """The converged step's figures (call before ``relax``, while u_prev is still u_n)."""
        comm = self.u_prev.function_space.mesh.comm
        self.dissipated_mJ += comm.allreduce(fem.assemble_scalar(self.work), op=MPI.SUM)

        def norm(form) -> float:
            b = fem.petsc.assemble_vector(form)
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            fem.petsc.set_bc(b, bcs, scale=0.0)
            value = b.norm()
            b.destroy()
            return value

        force = norm(self.force) if self.eta_over_dt.value != 0.0 else 0.0
        applied = norm(self.applied)
        return {"stabilization_viscosity_MPa_s": self.eta,
                "stabilization_force_ratio": force / applied if applied > 0.0 else 0.0,
                "stabilization_dissipated_mJ": self.dissipated_mJ}


@dataclass
class LoadSet:
    """Every load of a scene: t is set on all of them; their load vectors sum."""

    loads: list[Load] = field(default_factory=list)

    def set_load(self, t: float) -> None:
        for load in self.loads:
            load.set_load(t)

    @property
    def load_vector(self) -> ufl.Form | None:
        """d R / d t at the current state, the sum of the t-dependent loads' terms (None if no
        load depends on t)."""
        terms = [f for f in (load.load_vector for load in self.loads) if f is not None]
        return sum(terms[1:], terms[0]) if terms else None
