"""Fit a silicone law to uniaxial stress-strain data.

    python -m materials.fit power_law data.csv [--b 0.8 --d 3]
    python -m materials.fit yeoh data.csv [--order 3]

``data.csv`` has two columns, engineering strain (-) and nominal stress (kPa), with a
header line.  The result is printed as a TOML preset block for ``materials/presets.toml``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares, nnls

from .errors import MaterialError

PSI_TO_KPA = 6.894757


def read_curve(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read (strain, stress_kPa) from a two-column CSV with a header line."""
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise MaterialError(f"{path}: cannot read a strain,stress_kPa table ({exc})") from None
    if data.shape[1] < 2 or data.shape[0] < 2:
        raise MaterialError(f"{path}: need at least two rows of strain,stress_kPa")
    strain, stress = data[:, 0], data[:, 1]
    if np.any(strain <= 0) or np.any(stress <= 0):
        raise MaterialError(f"{path}: strain and stress must be positive (tension data)")
    return strain, stress


def fit_power_law(
    strain: np.ndarray, stress_kPa: np.ndarray, b: float | None = None, d: float | None = None
) -> dict[str, float]:
    """Least-squares fit of sigma = a eps^b + c eps^d in relative error.

    With b and d given the problem is linear in (a, c), solved with a, c >= 0 (non-negative
    least squares); otherwise b in (0, 1) and d in (1, 10) are fitted too (bounded
    trust-region least squares).  Either way the constants satisfy the law's own ranges
    (``power_law`` refuses c_kPa < 0: a negative stiffening term softens without bound), so
    what is printed is what a scene accepts.
    """
    strain = np.asarray(strain, dtype=float)
    stress_kPa = np.asarray(stress_kPa, dtype=float)

    def linear(bb: float, dd: float) -> tuple[float, float]:
        G = np.stack([strain ** bb, strain ** dd], axis=1) / stress_kPa[:, None]
        (a, c), _ = nnls(G, np.ones_like(stress_kPa))
        return float(a), float(c)

    if b is not None and d is not None:
        a, c = linear(b, d)
        return {"a_kPa": a, "b": b, "c_kPa": c, "d": d}

    def residual(p: np.ndarray) -> np.ndarray:
        a, bb, c, dd = p
        return (a * strain ** bb + c * strain ** dd) / stress_kPa - 1.0

    a0, c0 = linear(b or 0.8, d or 3.0)
    lo = [0.0, 0.01 if b is None else b - 1e-12, 0.0, 1.01 if d is None else d - 1e-12]
    hi = [np.inf, 0.99 if b is None else b + 1e-12, np.inf, 10.0 if d is None else d + 1e-12]
    x0 = [max(a0, 1e-6), b or 0.8, max(c0, 1e-9), d or 3.0]
    sol = least_squares(residual, x0, bounds=(lo, hi))
    a, bb, c, dd = (float(v) for v in sol.x)
    return {"a_kPa": a, "b": bb, "c_kPa": c, "d": dd}


def fit_yeoh(strain: np.ndarray, stress_kPa: np.ndarray, order: int = 3) -> dict[str, list[float]]:
    """Linear least squares for the Yeoh C_i (MPa) from incompressible uniaxial data.

    Nominal stress P = 2 (lam - lam^-2) sum_i i C_i (I1 - 3)^(i-1), linear in C_i.
    """
    lam = 1.0 + np.asarray(strain, dtype=float)
    x = lam ** 2 + 2.0 / lam - 3.0
    P = 1e-3 * np.asarray(stress_kPa, dtype=float)
    G = np.stack([2.0 * (lam - lam ** -2) * i * x ** (i - 1) for i in range(1, order + 1)], axis=1)
    coef, *_ = np.linalg.lstsq(G / P[:, None], np.ones_like(P), rcond=None)
    return {"C_MPa": [float(v) for v in coef]}


def datasheet_points(modulus100_psi: float, tensile_psi: float, elongation_pct: float) -> tuple[np.ndarray, np.ndarray]:
    """The two tension points a Smooth-On data sheet gives: (100 %, M100) and (break, UTS)."""
    strain = np.array([1.0, elongation_pct / 100.0])
    stress = PSI_TO_KPA * np.array([modulus100_psi, tensile_psi])
    return strain, stress


def check_fit(law: str, params: dict) -> None:
    """Build the law from the fitted constants exactly as a scene would (6 significant digits,
    as printed): a fit the law refuses fails here, with the law's reason."""
    from .presets import make_law

    rounded = {k: ([float(f"{c:.6g}") for c in v] if isinstance(v, list) else float(f"{v:.6g}"))
               for k, v in params.items()}
    try:
        make_law(law, rounded)
    except MaterialError as exc:
        raise MaterialError(f"the fitted {law} constants {rounded} are refused by the law: {exc}") from None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m materials.fit", description=__doc__.splitlines()[0])
    ap.add_argument("law", choices=["power_law", "yeoh"])
    ap.add_argument("csv", type=Path, help="strain (-), nominal stress (kPa), with a header line")
    ap.add_argument("--b", type=float, default=None, help="fix the power-law exponent b (0 < b < 1)")
    ap.add_argument("--d", type=float, default=None, help="fix the power-law exponent d (d > 1)")
    ap.add_argument("--order", type=int, default=3, help="Yeoh order N")
    args = ap.parse_args(argv)
    try:
        strain, stress = read_curve(args.csv)
        if args.law == "power_law":
            p = fit_power_law(strain, stress, args.b, args.d)
            model = p["a_kPa"] * strain ** p["b"] + p["c_kPa"] * strain ** p["d"]
            check_fit("power_law", p)
            print('law = "power_law"')
            for key in ("a_kPa", "b", "c_kPa", "d"):
                print(f"{key} = {p[key]:.6g}")
        else:
            y = fit_yeoh(strain, stress, args.order)
            lam = 1.0 + strain
            x = lam ** 2 + 2.0 / lam - 3.0
            dW = sum(i * c * x ** (i - 1) for i, c in enumerate(y["C_MPa"], start=1))
            model = 1e3 * 2.0 * (lam - lam ** -2) * dW
            check_fit("yeoh", y)
            print('law = "yeoh"\nC_MPa = [' + ", ".join(f"{c:.6g}" for c in y["C_MPa"]) + "]")
        print(f"# max relative error over the data: {100 * np.max(np.abs(model / stress - 1)):.2f} %")
    except MaterialError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
