"""The 1D radial reference itself: converged in its own discretization, and equal to the
incompressible closed form of the neo-Hookean tube as kappa/mu grows."""

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from fem.radial import radial_inflation
from materials.resolve import resolve_material
from scenes import MaterialSpec

A, B = 10.0, 20.0


def nh(kappa_over_mu: float):
    return resolve_material("wall", MaterialSpec(law="neo_hookean", params={"mu_MPa": 0.1},
                                                 kappa_over_mu=kappa_over_mu))


def test_reference_is_converged_in_its_own_mesh():
    m = nh(100.0)
    p = [0.02, 0.045]
    coarse = radial_inflation(m, A, B, p, n_elements=200)
    fine = radial_inflation(m, A, B, p, n_elements=800)
    assert np.max(np.abs(coarse - fine) / fine) < 1e-10


def incompressible_tube_pressure(a: float, mu: float) -> float:
    """Plane-strain incompressible neo-Hookean tube: p = mu int_a^b (lam^2 - lam^-2) dr / r,
    lam = r/R(r), R^2 = r^2 - a^2 + A^2 (Ogden, Non-linear elastic deformations, 5.3)."""
    b = np.sqrt(B ** 2 - A ** 2 + a ** 2)
    f = lambda r: (r ** 2 / (r ** 2 - a ** 2 + A ** 2) - (r ** 2 - a ** 2 + A ** 2) / r ** 2) / r  # noqa: E731
    return mu * quad(f, a, b, epsabs=1e-14, epsrel=1e-13)[0]


@pytest.mark.parametrize("p", [0.02, 0.045])
def test_reference_tends_to_incompressible_closed_form(p):
    a_exact = brentq(lambda a: incompressible_tube_pressure(a, 0.1) - p, A, 3 * A, xtol=1e-13)
    errors = []
    for ratio in (1e2, 1e3, 1e4):
        a = radial_inflation(nh(ratio), A, B, [p])[0]
        errors.append(abs(a - a_exact) / (a_exact - A))
    # compressibility error O(mu/kappa): falls about tenfold per decade of kappa/mu
    assert errors[2] < 2e-3
    assert errors[0] / errors[1] > 5 and errors[1] / errors[2] > 5
