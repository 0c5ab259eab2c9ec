"""Agreement between two series (FEM vs measurement, or two fidelities), as Bakeri et al.
(Appl. Sci. 2023) report it: Bland-Altman bias and 95 % limits of agreement, and ICC(3,1).

    python -m analysis.agreement a.csv b.csv [--column NAME]

Bland-Altman (Lancet 1986): d_i = a_i - b_i, bias = mean(d), limits bias -/+ 1.96 s_d with
s_d the sample standard deviation (n - 1).  ICC(3,1) (Shrout & Fleiss 1979, two-way mixed,
consistency, single measurement) for n subjects rated by k series:
    ICC(3,1) = (BMS - EMS) / (BMS + (k - 1) EMS),
BMS the between-subjects mean square, EMS the residual mean square of the two-way ANOVA.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BlandAltman:
    n: int
    bias: float
    sd: float
    lower: float
    upper: float


def bland_altman(a: np.ndarray, b: np.ndarray) -> BlandAltman:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1 or len(a) < 2:
        raise ValueError(f"bland_altman: need two 1D series of equal length >= 2, got {a.shape} and {b.shape}")
    d = a - b
    bias, sd = float(d.mean()), float(d.std(ddof=1))
    return BlandAltman(len(d), bias, sd, bias - 1.96 * sd, bias + 1.96 * sd)


def icc_3_1(ratings: np.ndarray) -> float:
    """ICC(3,1) of an (n subjects x k raters) table."""
    Y = np.asarray(ratings, dtype=float)
    if Y.ndim != 2 or Y.shape[0] < 2 or Y.shape[1] < 2:
        raise ValueError(f"icc_3_1: need an n x k table with n, k >= 2, got shape {Y.shape}")
    n, k = Y.shape
    grand = Y.mean()
    ss_rows = k * ((Y.mean(axis=1) - grand) ** 2).sum()
    ss_cols = n * ((Y.mean(axis=0) - grand) ** 2).sum()
    ss_err = ((Y - grand) ** 2).sum() - ss_rows - ss_cols
    bms = ss_rows / (n - 1)
    ems = ss_err / ((n - 1) * (k - 1))
    return float((bms - ems) / (bms + (k - 1) * ems))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m analysis.agreement")
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--column", type=int, default=1, help="0-based column of the value in both CSVs")
    args = ap.parse_args(argv)
    try:
        a = np.loadtxt(args.a, delimiter=",", skiprows=1, usecols=args.column, ndmin=1)
        b = np.loadtxt(args.b, delimiter=",", skiprows=1, usecols=args.column, ndmin=1)
        ba = bland_altman(a, b)
        icc = icc_3_1(np.c_[a, b])
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"n = {ba.n}, bias = {ba.bias:.6g}, 95 % limits of agreement [{ba.lower:.6g}, {ba.upper:.6g}], "
          f"ICC(3,1) = {icc:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
