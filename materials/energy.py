"""The strain energy of a region: isochoric law + volumetric energy + fiber families."""

from __future__ import annotations

from collections.abc import Sequence

import ufl

from .laws import Fiber, IsoLaw, Volumetric


def strain_energy(F, iso: IsoLaw, vol: Volumetric, fibers: Sequence[tuple[Fiber, object]] = (), slack=None):
    """W(F) = W_iso(I1bar) + U(J) + sum_f W_f(I4_f), a UFL expression in F.

    I1bar = J^(-2/3) tr C is used for the matrix so that the shear and bulk responses
    decouple.  Its J^(-2/3) also makes the residual non-finite as soon as J <= 0 at a
    quadrature point, which the solver uses to reject inverted trial iterates.  ``slack``
    (a UFL constant or None) is the stiffness fraction of slack tension-only threads
    (see ``Fiber``).
    """
    return _energy(F, iso, vol.psi_vol, fibers, slack)


def mixed_strain_energy(F, p, iso: IsoLaw, vol: Volumetric, fibers: Sequence[tuple[Fiber, object]] = (),
                        slack=None):
    """The two-field energy of the same material, u and p independent:
    Pi(F, p) = W_iso(I1bar) + p (J - 1) - U*(p) + sum_f W_f(I4_f).

    U* is the Legendre transform of U (``Volumetric.psi_vol_conjugate``), so dPi/dp = 0 gives
    J - 1 = U*'(p) = J(p) - 1, i.e. p = U'(J): eliminating p returns ``strain_energy`` exactly,
    and p is the Kirchhoff pressure of U.  Pi is concave in p; the discrete tangent is a saddle
    point (Taylor-Hood P2/P1 satisfies the inf-sup condition)."""
    return _energy(F, iso, lambda J: p * (J - 1.0) - vol.psi_vol_conjugate(p), fibers, slack)


def _energy(F, iso: IsoLaw, volumetric, fibers: Sequence[tuple[Fiber, object]], slack):
    """W_iso(I1bar) + volumetric(J) + sum_f W_f(I4_f): the isochoric and fiber terms both
    formulations share."""
    C = F.T * F
    J = ufl.det(F)
    I1bar = J ** (-2.0 / 3.0) * ufl.tr(C)
    W = iso.psi_iso(I1bar) + volumetric(J)
    for fiber, a0 in fibers:
        W = W + fiber.psi(ufl.dot(a0, C * a0), slack)
    return W
