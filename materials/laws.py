"""Hyperelastic laws as small validated dataclasses.

Units inside the simulator: mm, N, MPa (N/mm^2).  Every law exposes

* ``psi_iso(I1bar)``: the isochoric strain energy density as a UFL expression (MPa),
* ``dpsi_np(x)``: dW/dI1bar as a NumPy function of x = I1bar - 3, used by the
  stability check, the fitting tools and the closed-form tests (never by the FEM).

Stresses and tangents are never written by hand: the FEM differentiates the total
energy with ``ufl.diff`` / ``ufl.derivative`` (see ``fem.kinematics``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import ufl

from .errors import MaterialError


def _check_range(law: str, name: str, value: float, lo: float | None, hi: float | None, unit: str,
                 key: str | None = None) -> None:
    """Reject a parameter outside [lo, hi] with a one-line message naming it; ``key`` is the
    material table's field that holds it (default: ``name``; "" when no single field does)."""
    key = name if key is None else key
    if not math.isfinite(value):
        raise MaterialError(f"{law}.{name} = {value} is not a finite number ({unit})", key=key)
    if lo is not None and value < lo:
        raise MaterialError(f"{law}.{name} = {value} {unit} is below its minimum {lo} {unit}", key=key)
    if hi is not None and value > hi:
        raise MaterialError(f"{law}.{name} = {value} {unit} is above its maximum {hi} {unit}", key=key)


# --------------------------------------------------------------------------------------
# Isochoric laws W(I1bar)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NeoHookean:
    """W = mu/2 (I1bar - 3).  Small-strain shear modulus mu."""

    mu_MPa: float

    def __post_init__(self) -> None:
        _check_range("neo_hookean", "mu_MPa", self.mu_MPa, 1e-9, 1e4, "MPa")

    @property
    def mu0(self) -> float:
        return self.mu_MPa

    def psi_iso(self, I1bar):
        return 0.5 * self.mu_MPa * (I1bar - 3)

    def dpsi_np(self, x: np.ndarray) -> np.ndarray:
        return np.full_like(np.asarray(x, dtype=float), 0.5 * self.mu_MPa)


@dataclass(frozen=True)
class Yeoh:
    """Yeoh law of order N: W = sum_i C_i (I1bar - 3)^i, i = 1..N.

    Bakeri et al. (Appl. Sci. 2023) print the Yeoh energy with I2 and I3 terms; the Yeoh
    model is by definition a function of the first invariant only, so the standard
    I1bar-only form is implemented here, with the compressibility in a separate
    volumetric energy.  C_i may be negative (the A10 preset); only C1 > 0 is required,
    so that the reference state has a positive shear modulus mu = 2 C1.
    """

    C_MPa: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.C_MPa) < 1 or len(self.C_MPa) > 6:
            raise MaterialError(f"yeoh.C_MPa must have 1 to 6 coefficients, got {len(self.C_MPa)}", key="C_MPa")
        for i, c in enumerate(self.C_MPa, start=1):
            _check_range("yeoh", f"C{i}", c, -1e4, 1e4, "MPa", key="C_MPa")
        _check_range("yeoh", "C1", self.C_MPa[0], 1e-9, None, "MPa", key="C_MPa")

    @property
    def mu0(self) -> float:
        return 2.0 * self.C_MPa[0]

    def psi_iso(self, I1bar):
        x = I1bar - 3
        return sum(c * x ** i for i, c in enumerate(self.C_MPa, start=1))

    def dpsi_np(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return sum(i * c * x ** (i - 1) for i, c in enumerate(self.C_MPa, start=1))


def _uniaxial_x(eps: np.ndarray) -> np.ndarray:
    """I1 - 3 of incompressible uniaxial stretch lam = 1 + eps."""
    lam = 1.0 + eps
    return lam ** 2 + 2.0 / lam - 3.0


@dataclass(frozen=True)
class PowerLaw:
    """The power-law silicone model of fiber-reinforced actuator papers, as an energy.

    The uniaxial law is nominal stress sigma = a eps^b + c eps^d (kPa, engineering strain,
    0 < b < 1 < d).  Its slope is infinite at eps = 0, so the b-term is regularized as
        a eps (eps^2 + eps_reg^2)^((b-1)/2),
    which equals a eps^b for eps >> eps_reg and has the finite slope a eps_reg^(b-1) at 0.

    The isotropic energy W(I1bar) is built from its derivative: for an incompressible
    uniaxial stretch, sigma = 2 (lam - lam^-2) W'(I1).  W'(x), x = I1bar - 3, is expanded in
        (x + delta)^q,  q in {(b-1)/2, 0, 1/2, 1, 3/2, 2},  delta = 3 eps_reg^2,
    whose first member carries the small-strain behaviour x^((b-1)/2) ~ eps^(b-1) of the
    b-term, and the coefficients are fitted by linear least squares to the regularized
    law over eps in [0, eps_fit_max] (relative error).  W itself is the exact antiderivative
    of that series, so the energy is smooth at the reference state (delta > 0) and every
    stress and tangent comes from differentiating it.  ``fit_error`` records the maximum
    relative error of the energy's uniaxial response against the raw law for
    eps in [5 eps_reg, eps_fit_max]; construction fails if it exceeds 1 %.
    """

    a_kPa: float
    b: float
    c_kPa: float
    d: float
    eps_reg: float = 0.01
    eps_fit_max: float = 1.5
    coeffs: tuple[float, ...] = field(init=False, repr=False)
    exponents: tuple[float, ...] = field(init=False, repr=False)
    fit_error: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _check_range("power_law", "a_kPa", self.a_kPa, 1e-6, 1e6, "kPa")
        _check_range("power_law", "c_kPa", self.c_kPa, 0.0, 1e6, "kPa")
        _check_range("power_law", "b", self.b, 1e-3, 0.999, "-")
        _check_range("power_law", "d", self.d, 1.001, 10.0, "-")
        _check_range("power_law", "eps_reg", self.eps_reg, 1e-4, 0.05, "-")
        _check_range("power_law", "eps_fit_max", self.eps_fit_max, 0.2, 5.0, "-")
        qs = ((self.b - 1.0) / 2.0, 0.0, 0.5, 1.0, 1.5, 2.0)
        eps = np.linspace(1e-4, self.eps_fit_max, 3000)
        lam = 1.0 + eps
        x = _uniaxial_x(eps)
        target = self.regularized_stress(eps)
        basis = 2.0 * (lam - lam ** -2)[:, None] * np.stack([(x + self.delta) ** q for q in qs], axis=1)
        weight = 1.0 / target
        coef, *_ = np.linalg.lstsq(basis * weight[:, None], target * weight, rcond=None)
        object.__setattr__(self, "coeffs", tuple(float(v) for v in coef))
        object.__setattr__(self, "exponents", qs)
        check = eps >= 5 * self.eps_reg
        raw = self.raw_stress(eps[check])
        err = float(np.max(np.abs(basis[check] @ coef - raw) / raw))
        object.__setattr__(self, "fit_error", err)
        if err > 0.01:
            raise MaterialError(
                f"power_law: no I1-energy reproduces a={self.a_kPa} kPa, b={self.b}, c={self.c_kPa} kPa, "
                f"d={self.d} within 1 % (got {100 * err:.2f} %) over eps in [{5 * self.eps_reg}, {self.eps_fit_max}]"
            )

    @property
    def delta(self) -> float:
        return 3.0 * self.eps_reg ** 2

    def raw_stress(self, eps: np.ndarray) -> np.ndarray:
        """The published relation, nominal stress in MPa."""
        eps = np.asarray(eps, dtype=float)
        return 1e-3 * (self.a_kPa * eps ** self.b + self.c_kPa * eps ** self.d)

    def regularized_stress(self, eps: np.ndarray) -> np.ndarray:
        eps = np.asarray(eps, dtype=float)
        soft = eps * (eps ** 2 + self.eps_reg ** 2) ** ((self.b - 1.0) / 2.0)
        return 1e-3 * (self.a_kPa * soft + self.c_kPa * eps ** self.d)

    @property
    def mu0(self) -> float:
        return 2.0 * float(self.dpsi_np(np.array(0.0)))

    def psi_iso(self, I1bar):
        x = I1bar - 3
        d = self.delta
        return sum(
            c * ((x + d) ** (q + 1) - d ** (q + 1)) / (q + 1) for c, q in zip(self.coeffs, self.exponents)
        )

    def dpsi_np(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return sum(c * (x + self.delta) ** q for c, q in zip(self.coeffs, self.exponents))


# --------------------------------------------------------------------------------------
# Volumetric energy and fibers
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Volumetric:
    """U(J) = kappa/4 (J^2 - 1 - 2 ln J).

    Convex in J for J > 0 (U'' = kappa/2 (1 + 1/J^2) > 0), grows without bound as J -> 0,
    and U'' = kappa at J = 1, so kappa is the small-strain bulk modulus.
    """

    kappa_MPa: float

    def __post_init__(self) -> None:
        _check_range("volumetric", "kappa_MPa", self.kappa_MPa, 1e-9, 1e7, "MPa", key="")

    def psi_vol(self, J):
        return 0.25 * self.kappa_MPa * (J ** 2 - 1 - 2 * ufl.ln(J))

    def dU_np(self, J: np.ndarray) -> np.ndarray:
        J = np.asarray(J, dtype=float)
        return 0.5 * self.kappa_MPa * (J - 1.0 / J)

    def J_of_p(self, p):
        """The inverse of p = U'(J) = kappa/2 (J - 1/J): J = x + sqrt(1 + x^2), x = p/kappa
        (the positive root of J^2 - 2 x J - 1 = 0).  UFL or numpy."""
        x = p / self.kappa_MPa
        return x + (1.0 + x * x) ** 0.5

    def psi_vol_conjugate(self, p):
        """U*(p) = sup_J [p (J - 1) - U(J)], the Legendre transform the mixed formulation uses:
        U*'(p) = J(p) - 1, U*(0) = 0.  Integrating J(s) - 1 from 0 to p:
        U*(p) = p^2/(2 kappa) + kappa/2 (x sqrt(1 + x^2) + asinh x) - p, x = p/kappa, where
        asinh x = ln(x + sqrt(1 + x^2)) = ln J(p).  For small p it is p^2/(2 kappa) + p^3/(6 kappa^2)."""
        k = self.kappa_MPa
        x = p / k
        root = (1.0 + x * x) ** 0.5
        return p * p / (2.0 * k) + 0.5 * k * (x * root + ufl.ln(x + root)) - p


@dataclass(frozen=True)
class Fiber:
    """Fiber family: W_f = E/8 (I4 - 1)^2, for I4 > 1 only when ``tension_only`` (threads).

    A tension-only family has a kink in its tangent at I4 = 1, where every thread sits in the
    reference state.  Newton started there can cycle between active sets (measured: the 60 mm
    actuator on the Marechal Dragon Skin 10 never converged its first 0.2 kPa step); the FEM
    therefore solves its first load step with the slack threads given their full stiffness
    (``slack``, a UFL constant: 1 there, 0 otherwise) and then re-solves the same load with
    slack = 0 from that state (``fem.stepping.ramp``): every recorded state is tension-only.
    A family that also resists compression (``tension_only = False``) is a stiff film on a soft
    substrate: under compressive strain of order (E_substrate / E)^(2/3) it wrinkles, and a
    model with such a film shows the near-singular tangents of that instability; threads and
    fabrics buckle out of their plane instead, so they are tension-only.

    I4 = a0 . C a0 is the squared stretch along the unit reference direction a0.  The
    small-strain stiffness along a0 is E (smeared modulus of the fiber layer: fiber
    modulus times volume fraction).  I4 is used rather than its isochoric part: splitting
    anisotropic terms into isochoric parts makes fibers respond to pure volume change.
    """

    E_MPa: float
    tension_only: bool = True
    # A toe of width d = toe_I4 in x = I4 - 1 (tension-only only): the stress dW/dI4 = E/4 r(x)
    # with r = x^2 / (2 d) on [0, d] and x - d/2 beyond, so W is C^2 (its second derivative
    # rises linearly from 0 to E/4 over the toe) instead of jumping from 0 to E/4 at x = 0:
    #     W = E x^3 / (24 d)                    0 <= x <= d
    #     W = E/8 x^2 - E/8 d x + E/24 d^2      x >= d
    # (a fabric's crimp straightening, and what keeps Newton from cycling between active sets
    # where threads sit at zero strain at equilibrium).  A taut thread's stress is E d / 8 below
    # the sharp law's; d = 0 is the sharp law.
    toe_I4: float = 0.0

    def __post_init__(self) -> None:
        _check_range("fiber", "E_MPa", self.E_MPa, 0.0, 1e6, "MPa", key="fibers")
        _check_range("fiber", "toe_I4", self.toe_I4, 0.0, 0.05, "-", key="fibers")

    def psi(self, I4, slack=None):
        # Active from I4 = 1 on (not just above it): at the reference state the tangent then
        # carries the fiber stiffness, and the first Newton step of a pressurized, reinforced
        # wall sees the fibers instead of ballooning without them.
        w = self.E_MPa / 8.0 * (I4 - 1) ** 2
        if not self.tension_only:
            return w
        d = self.toe_I4
        if d == 0.0:
            law = ufl.conditional(ufl.ge(I4, 1.0 - 1e-12), w, 0.0)
        else:
            x = I4 - 1.0
            toe = self.E_MPa * x ** 3 / (24.0 * d)
            taut = self.E_MPa / 8.0 * x ** 2 - self.E_MPa / 8.0 * d * x + self.E_MPa / 24.0 * d ** 2
            law = ufl.conditional(ufl.ge(x, d), taut, ufl.conditional(ufl.gt(x, 0.0), toe, 0.0))
        if slack is None:
            return law
        # The first step's slack continuation blends the whole law with the linear thread,
        # s w + (1 - s) W: at s = 1 the threads are linear in tension and compression alike (a
        # smooth first solve), at s = 0 the tension-only law exactly.  For the sharp law this is
        # w in tension and s w in compression; with a toe, blending only the compressed branch
        # would leave at s = 1 a tangent that jumps from E/4 to the toe's 0 at x = 0 (the full
        # model of DS20 8-10-16 then failed its first step down to dt_min).
        return slack * w + (1.0 - slack) * law

    def dpsi_np(self, I4: np.ndarray) -> np.ndarray:
        x = np.asarray(I4, dtype=float) - 1.0
        d = self.E_MPa / 4.0 * x
        if not self.tension_only:
            return d
        if self.toe_I4 == 0.0:
            return np.where(x > 0.0, d, 0.0)
        r = np.where(x >= self.toe_I4, x - self.toe_I4 / 2.0, x ** 2 / (2.0 * self.toe_I4))
        return np.where(x > 0.0, self.E_MPa / 4.0 * r, 0.0)


IsoLaw = NeoHookean | Yeoh | PowerLaw


def scale_law(law: IsoLaw, s: float) -> IsoLaw:
    """The same law with every stress multiplied by ``s`` (all its moduli scaled by s).

    The one-parameter family of the calibrate-then-predict protocol: the shape of the
    stress-strain curve is the measured one, only its level moves."""
    import dataclasses

    _check_range("scale_law", "stress_scale", s, 0.1, 10.0, "-")
    if s == 1.0:
        return law
    if isinstance(law, NeoHookean):
        return dataclasses.replace(law, mu_MPa=s * law.mu_MPa)
    if isinstance(law, Yeoh):
        return dataclasses.replace(law, C_MPa=tuple(s * c for c in law.C_MPa))
    return dataclasses.replace(law, a_kPa=s * law.a_kPa, c_kPa=s * law.c_kPa)
