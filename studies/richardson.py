"""Richardson extrapolation and the grid-convergence index (Roache) over nested refinements.

Levels r = 1, 2, 3 have h_i = h_1 / r_i.  With three values the observed order p solves
(f1 - f2) / (f2 - f3) = (h1^p - h2^p) / (h2^p - h3^p); the limit is f3 + (f3 - f2) / ((r3/r2)^p - 1)
and the GCI is 1.25 |f_inf - f3|.  With two levels and an order from elsewhere, the safety
factor is 3.
"""

from __future__ import annotations

from typing import Any

LEVELS = (1, 2, 3)


def observed_order(f: tuple[float, float, float], r: tuple[int, int, int] = LEVELS) -> float | None:
    """p with (f1 - f2) / (f2 - f3) = (h1^p - h2^p) / (h2^p - h3^p), h_i = 1 / r_i (bisection
    on p in (0.05, 12)); None if the differences do not decrease monotonically (no asymptotic
    range)."""
    d12, d23 = f[0] - f[1], f[1] - f[2]
    if d12 == 0 or d23 == 0 or (d12 > 0) != (d23 > 0) or abs(d23) >= abs(d12):
        return None
    h = [1.0 / x for x in r]
    target = d12 / d23

    def g(p: float) -> float:
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - target

    lo, hi = 0.05, 12.0
    if g(lo) * g(hi) > 0:
        return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(lo) * g(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def richardson(f: tuple[float, float, float], r: tuple[int, int, int] = LEVELS) -> dict[str, Any]:
    """The observed order, the extrapolated value and the GCI error estimate of the finest."""
    p = observed_order(f, r)
    if p is None:
        return unextrapolated(f[1], f[2], "differences not monotone: no order")
    return {"observed_order": p, **extrapolate(f[1], f[2], r[2] / r[1], p, 1.25)}


def unextrapolated(f_coarse: float, f_fine: float, note: str) -> dict[str, Any]:
    """No order to extrapolate with: the finest value, its change from the coarser level as the
    error estimate."""
    change = abs(f_fine - f_coarse)
    return {"observed_order": None, "extrapolated": f_fine, "error_estimate": change,
            "error_estimate_rel": change / abs(f_fine), "note": note}


def extrapolate(f_coarse: float, f_fine: float, ratio: float, p: float, safety: float) -> dict[str, float]:
    """Richardson from two levels h and h / ratio at order p; the GCI with ``safety`` (Roache:
    1.25 where the order is observed on three grids, 3 where it is not observed on these)."""
    f_inf = f_fine + (f_fine - f_coarse) / (ratio ** p - 1.0)
    gci = safety * abs(f_inf - f_fine)
    return {"extrapolated": f_inf, "error_estimate": gci, "error_estimate_rel": gci / abs(f_inf),
            "finest_error_rel": abs(f_fine / f_inf - 1.0), "safety_factor": safety}
