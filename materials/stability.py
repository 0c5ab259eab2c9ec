"""Drucker stability of incompressible isotropic I1 laws in the three standard tests.

For W(I1) the nominal stress of each homogeneous test is T = 2 g(lam) W'(I1(lam)):
    uniaxial      I1 = lam^2 + 2/lam        g = lam - lam^-2
    equibiaxial   I1 = 2 lam^2 + lam^-4     g = lam - lam^-5
    pure shear    I1 = lam^2 + 1 + lam^-2   g = lam - lam^-3
Drucker's postulate in each test requires dT/dlam > 0.  We scan lam in [0.1, 10]
(nominal strain -0.9 to 9, the range Abaqus checks) and report every interval where it fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .laws import IsoLaw

TESTS = {
    "uniaxial": (lambda l: l ** 2 + 2.0 / l, lambda l: l - l ** -2),
    "equibiaxial": (lambda l: 2.0 * l ** 2 + l ** -4, lambda l: l - l ** -5),
    "pure_shear": (lambda l: l ** 2 + 1.0 + l ** -2, lambda l: l - l ** -3),
}


@dataclass(frozen=True)
class StabilityReport:
    unstable: dict[str, list[tuple[float, float]]]  # test -> stretch intervals
    negative_dW_dI1: list[tuple[float, float]]  # I1 - 3 intervals where W'(I1) <= 0

    @property
    def stable(self) -> bool:
        return not any(self.unstable.values()) and not self.negative_dW_dI1

    @property
    def onset_I1bar_minus_3(self) -> float:
        """The smallest I1 - 3 of any unstable state (inf for a stable law).  A deformation
        path from the reference state passes every I1 - 3 below its largest, so a run whose
        largest I1bar - 3 stays below this never met an unstable state of the three tests."""
        ends = [float(I1(lam) - 3.0) for test, iv in self.unstable.items() for a, b in iv
                for lam, I1 in ((a if a >= 1.0 else b, TESTS[test][0]),)]
        ends += [a for a, _ in self.negative_dW_dI1]
        return min(ends, default=math.inf)

    def summary(self) -> str:
        parts = [
            f"{test} stretch " + ", ".join(f"{a:.3g}-{b:.3g}" for a, b in iv)
            for test, iv in self.unstable.items()
            if iv
        ]
        if self.negative_dW_dI1:
            parts.append("dW/dI1 < 0 for I1-3 in " + ", ".join(f"{a:.3g}-{b:.3g}" for a, b in self.negative_dW_dI1))
        return "; ".join(parts) if parts else "stable"


def _intervals(x: np.ndarray, bad: np.ndarray) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    i, n = 0, len(x)
    while i < n:
        if bad[i]:
            j = i
            while j + 1 < n and bad[j + 1]:
                j += 1
            out.append((float(x[i]), float(x[j])))
            i = j + 1
        else:
            i += 1
    return out


def drucker_check(law: IsoLaw, lam_min: float = 0.1, lam_max: float = 10.0, n: int = 20001) -> StabilityReport:
    lam = np.geomspace(lam_min, lam_max, n)
    unstable = {}
    for test, (I1, g) in TESTS.items():
        T = 2.0 * g(lam) * law.dpsi_np(I1(lam) - 3.0)
        slope = np.gradient(T, lam)
        unstable[test] = _intervals(lam, slope <= 0.0)
    x = np.linspace(0.0, 20.0, 200001)
    neg = _intervals(x, law.dpsi_np(x) <= 0.0)
    return StabilityReport(unstable=unstable, negative_dW_dI1=neg)
