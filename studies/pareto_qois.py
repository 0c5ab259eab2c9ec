"""The quantities of interest of ``make pareto``'s families, read off a run's history.

A key quantity sits between load steps (p180, the angle at 40 kPa): each reader takes the
quadratic through the three samples nearest it, exact on a quadratic history, where linear
interpolation between steps of 2 % would add an error of the step's size squared.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def quadratic_at(x: np.ndarray, y: np.ndarray, x0: float) -> float | None:
    """y at x0 by the quadratic through the three samples nearest x0 (the histories are smooth
    between load steps; linear interpolation would add an error of the step's size squared)."""
    tol = 1e-9 * float(np.max(np.abs(x))) if len(x) else 0.0  # a step that landed on x0 up to rounding
    if len(x) < 2 or not x[0] - tol <= x0 <= x[-1] + tol:
        return None
    if len(x) == 2:
        return float(np.interp(x0, x, y))
    i = int(np.clip(np.searchsorted(x, x0), 1, len(x) - 1))  # x[i - 1] <= x0 <= x[i]
    # the bracketing pair and the nearer of its two neighbours
    j = i - 2 if i == len(x) - 1 or (i >= 2 and x0 - x[i - 2] < x[i + 1] - x0) else i - 1
    j = min(max(0, j), len(x) - 3)
    xs, ys = x[j:j + 3], y[j:j + 3]
    return float(np.polyval(np.polyfit(xs - x0, ys, 2), 0.0))


def crossing(p: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """The pressure where y (increasing) first reaches ``level``: the root of the quadratic
    through the samples around the crossing."""
    above = np.flatnonzero(y >= level)
    if above.size == 0 or above[0] == 0:
        return None
    i = int(above[0])
    if len(p) < 3:
        return float(np.interp(level, y[i - 1:i + 1], p[i - 1:i + 1]))
    j = min(max(0, i - 2), len(p) - 3)  # the crossing's pair and the sample before it
    c = np.polyfit(p[j:j + 3], y[j:j + 3] - level, 2)
    roots = [r.real for r in np.roots(c) if abs(r.imag) < 1e-12 and p[i - 1] - 1e-9 <= r.real <= p[i] + 1e-9]
    return float(roots[0]) if roots else float(np.interp(level, y[i - 1:i + 1], p[i - 1:i + 1]))


def _series(history: list[dict[str, Any]], x: str, y: str) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([0.0] + [s[x] for s in history]), np.array([0.0] + [s[y] for s in history]))


def free_qois(history: list[dict[str, Any]]) -> dict[str, float | None]:
    p, a = _series(history, "pressure_kPa", "tip_angle_deg")
    return {"p180_kPa": crossing(p, a, 180.0), "angle_deg_at_20kPa": quadratic_at(p, a, 20.0),
            "angle_deg_at_40kPa": quadratic_at(p, a, 40.0), "angle_deg_at_100kPa": quadratic_at(p, a, 100.0)}


def short_qois(history: list[dict[str, Any]]) -> dict[str, float | None]:
    """The 10 mm segment of the order study: its tip angle at 40 kPa."""
    p, a = _series(history, "pressure_kPa", "tip_angle_deg")
    return {"angle_deg_at_40kPa": quadratic_at(p, a, 40.0)}


def block_qois(history: list[dict[str, Any]]) -> dict[str, float | None]:
    p, f = _series(history, "pressure_kPa", "block_force_N")
    _, d = _series(history, "pressure_kPa", "max_deflection_mm")
    return {"block_force_N_at_75kPa": quadratic_at(p, f, 75.0), "block_force_N_at_25kPa": quadratic_at(p, f, 25.0),
            "max_deflection_mm_at_75kPa": quadratic_at(p, np.abs(d), 75.0)}


def cuff_qois(history: list[dict[str, Any]]) -> dict[str, float | None]:
    p, z = _series(history, "pressure_mmHg", "inflation_mm")
    return {"inflation_mm_at_120mmHg": quadratic_at(p, z, 120.0), "inflation_mm_at_60mmHg": quadratic_at(p, z, 60.0)}
