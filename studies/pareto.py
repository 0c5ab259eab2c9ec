"""``make pareto``: what each fidelity costs and how far it is from the converged answer.

For every scene family (``FAMILIES``):

1. **The reference.**  The family's scene at ``refine`` = 1, 2, 3: nested refinements of one
   structured grid, each dividing every grid interval (the one-element fiber layer, inner wall,
   SCL, cuff layers included) 1, 2, 3 times, so h = h1 / r through the thickness too.  P2,
   degree-4 quadrature, Newton to rtol 1e-9.  From the three values of the key quantity, the
   observed order p solves (f1 - f2) / (f2 - f3) = (1 - 2^-p) / (2^-p - 3^-p); the
   Richardson-extrapolated value is f3 + (f3 - f2) / ((3/2)^p - 1) and its error estimate is
   the grid-convergence index 1.25 |f_inf - f3| (Roache's safety factor for three grids).
   Where refine = 3 is out of reach (the bending families, the six-chamber cuff), two levels
   are extrapolated at the order of an ``OrderStudy`` (a smaller model with the same section and
   grid, at refine 1, 2, 3), with the two-grid safety factor 3.
2. **The ladder.**  Points that vary the mesh (size, refinement), the element, the quadrature
   degree, the Newton tolerance and the step control.  Each point records wall time, DOFs, Newton
   iterations (total, median per accepted step), peak memory and its error against f_inf.
3. **The presets.**  The case's own ``fast`` and ``accurate`` fidelities (``baseline`` is
   ``fast`` as it was before this study re-chose it, or the scene's default, kept as a point) run
   in the same invocation on the same ranks, so every wall-time target is also a ratio against
   ``baseline``.

Every point runs as its own ``mpirun -n NP python -m fem run`` on an overlay scene written to
``results/pareto/scenes/<family>/<point>.toml``, one at a time (the wall times are not shared
with another run).  A point whose folder already holds a finished run of the same resolved scene
is read, not rerun (``studies.runner.load_record``: an edit of a preset the point does not run
does not count).  Files: ``results/pareto/<family>.json``, ``<family>.png`` (error against wall
time, log-log, the measured front, fast / accurate / baseline marked) and ``summary.md``.

Each family models only what its quantities need: the free-bending ramp stops at 185 deg, the
block-force ramp at 100 kPa, the cuff chamber's at 120 mmHg (the hold and the release of the
cycle retrace it: the material is elastic and the run quasi-static).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from fnmatch import fnmatch
from pathlib import Path
from typing import Any

import numpy as np

from .runner import read_sidecar, run_many

# ------------------------------------------------------------------------------------------
# Quantities of interest from a run's history
# ------------------------------------------------------------------------------------------


def _quadratic_at(x: np.ndarray, y: np.ndarray, x0: float) -> float | None:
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
    return {"p180_kPa": crossing(p, a, 180.0), "angle_deg_at_20kPa": _quadratic_at(p, a, 20.0),
            "angle_deg_at_40kPa": _quadratic_at(p, a, 40.0), "angle_deg_at_100kPa": _quadratic_at(p, a, 100.0)}


def short_qois(history: list[dict[str, Any]]) -> dict[str, float | None]:
    """The 10 mm segment of the order study: its tip angle at 40 kPa."""
    p, a = _series(history, "pressure_kPa", "tip_angle_deg")
    return {"angle_deg_at_40kPa": _quadratic_at(p, a, 40.0)}


def block_qois(history: list[dict[str, Any]]) -> dict[str, float | None]:
    p, f = _series(history, "pressure_kPa", "block_force_N")
    _, d = _series(history, "pressure_kPa", "max_deflection_mm")
    return {"block_force_N_at_75kPa": _quadratic_at(p, f, 75.0), "block_force_N_at_25kPa": _quadratic_at(p, f, 25.0),
            "max_deflection_mm_at_75kPa": _quadratic_at(p, np.abs(d), 75.0)}


def cuff_qois(history: list[dict[str, Any]]) -> dict[str, float | None]:
    p, z = _series(history, "pressure_mmHg", "inflation_mm")
    return {"inflation_mm_at_120mmHg": _quadratic_at(p, z, 120.0), "inflation_mm_at_60mmHg": _quadratic_at(p, z, 60.0)}


# ------------------------------------------------------------------------------------------
# Families and their ladders
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Point:
    """One fidelity: its [fidelity] table, or ``preset``, the case's own fidelity of that name;
    the [solver] and [geometry] keys it changes."""

    label: str
    fidelity: dict[str, Any] | None = None
    solver: dict[str, Any] = field(default_factory=dict)
    preset: str = ""  # run the case's own [fidelity.<preset>] instead of ``fidelity``
    geometry: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class OrderStudy:
    """Where the finest nested level of a family is out of reach: the same section, materials
    and grid on a shorter model (``overlay``; the bending actuators: a 10 mm bending segment to
    40 kPa), at refine 1, 2, 3, give the observed order that extrapolates the family's two
    levels (with the two-grid safety factor 3: the order is not observed on the family itself)."""

    case: str
    overlay: str
    key: str
    qois: Callable[[list[dict[str, Any]]], dict[str, float | None]]
    name: str = "order"
    fidelity: dict[str, Any] = field(default_factory=dict)  # keys its levels add to the grid
    grid: dict[str, Any] | None = None  # its level-1 grid, where it is not the family's


@dataclass(frozen=True)
class Family:
    case: str
    key: str
    qois: Callable[[list[dict[str, Any]]], dict[str, float | None]]
    grid: dict[str, Any]  # the level-1 grid of the reference (mesh_size_mm and step control)
    overlay: str  # TOML the family adds to the case (its stop, ...)
    ladder: tuple[Point, ...]
    reference_solver: dict[str, Any] = field(default_factory=dict)
    levels: tuple[int, ...] = (1, 2, 3)
    order_study: OrderStudy | None = None
    why_levels: str = ""  # why a family stops at two levels (measured cost of the third)
    # levels run only when asked (--levels), and read wherever a finished run of them exists: the
    # family then has three levels and its own observed order (``finished_levels``)
    extra_levels: tuple[int, ...] = ()
    # the order study again on another discretization (Q2 hexahedra): its own order and limit,
    # reported beside the order study's (two discretizations of one problem must share the limit)
    cross_checks: tuple[OrderStudy, ...] = ()


# Today's solver settings of the bending scenes (before this study) and the measured better ones:
# no chord steps, the tangent predictor.  Newton tolerances: TIGHT for references, 1e-6 where the
# discretization error is far larger (the fidelity's newton_rtol).
OLD_BENDING_SOLVER = {"rtol": 1e-9, "jacobian_reuse_ratio": 0.2, "predictor": "secant"}
NEW_SOLVER = {"jacobian_reuse_ratio": 0.0, "predictor": "tangent"}
# The free-bending scenes' since: the parabola through the last three converged states
# (base_free.toml; the block scenes keep the tangent predictor, base_block.toml).
FREE_SOLVER = {**NEW_SOLVER, "predictor": "quadratic"}
TIGHT = {"rtol": 1e-9, **NEW_SOLVER}
P2Q2 = {"degree": 2, "quadrature_degree": 2, "geometry_order": 1}
P2Q4 = {"degree": 2, "quadrature_degree": 4, "geometry_order": 1}
BENDING_STEPS = {"dt_initial": 0.01, "dt_min": 1e-4, "dt_max": 0.05}
REFERENCE_STEPS = {"dt_initial": 0.01, "dt_min": 1e-4, "dt_max": 0.02}
LOOSE = {"newton_rtol": 1e-6}
HEX = {"cell": "hexahedron"}
CUFF_BIG_STEPS = {"dt_initial": 0.1, "dt_min": 1e-4, "dt_max": 0.25}  # of the 37 s cycle


# The graded zones at the clamp and the tip (geometry/actuator.py), set by a fidelity for itself
# (Fidelity.mesh): 1 mm at a quarter of the mesh size along the axis (the DS10 8-10-16 accurate
# preset's), and 2 mm at the same size
ZONES1 = {"root_zone_mm": 1.0, "tip_zone_mm": 1.0, "zone_size_factor": 0.25}
ZONES2 = {"root_zone_mm": 2.0, "tip_zone_mm": 2.0, "zone_size_factor": 0.25}


def _bending_ladder(solver: dict[str, Any]) -> tuple[Point, ...]:
    """The fast and accurate presets before this study (baseline, accurate_before) and the
    scenes' presets now, then one lever at a time from the baseline (chord steps off, the
    tangent predictor, the looser Newton tolerance), then mesh, quadrature, element, and the
    graded zones at the clamp and the tip.  ``solver``: the scenes' solver now, of every point
    after the levers (FREE_SOLVER for free bending, NEW_SOLVER for the block); h4_q2_tangent is
    h4_q2 with the tangent predictor, the free scenes' fast before the quadratic one."""
    h4 = {"mesh_size_mm": 4.0, **BENDING_STEPS}
    return (
        Point("baseline", {**h4, **P2Q2}, OLD_BENDING_SOLVER),
        Point("accurate_before", {"mesh_size_mm": 2.0, **P2Q4, **BENDING_STEPS, "dt_max": 0.03}, OLD_BENDING_SOLVER),
        Point("fast", preset="fast"),
        Point("accurate", preset="accurate"),
        Point("lever_no_chord", {**h4, **P2Q2}, {**OLD_BENDING_SOLVER, "jacobian_reuse_ratio": 0.0}),
        Point("lever_tangent", {**h4, **P2Q2}, TIGHT),
        Point("h4_q2", {**h4, **P2Q2, **LOOSE}, solver),
        Point("h4_q2_tangent", {**h4, **P2Q2, **LOOSE}, NEW_SOLVER),
        Point("h4_q4", {**h4, **P2Q4, **LOOSE}, solver),
        Point("h4_q2_axial12", {**h4, **P2Q2, **LOOSE}, solver, geometry={"axial_size_factor": 3.0}),
        Point("h2_q2", {"mesh_size_mm": 2.0, **P2Q2, **BENDING_STEPS, **LOOSE}, solver),
        Point("h4r2_p1", {**h4, "refine": 2, "degree": 1, "quadrature_degree": 2, "geometry_order": 1, **LOOSE},
              solver),
        # twice the divisions across (every thin layer two elements thick), the same 8 mm along
        Point("h4r2_axial8_q2", {**h4, "refine": 2, **P2Q2, **LOOSE}, solver,
              geometry={"axial_size_factor": 4.0}),
        # Q2 hexahedra on the same grid boxes (the same nodes, so the same DOFs as P2 tetrahedra):
        # 3 x 3 x 3 Gauss points (q4), and the reduced 2 x 2 x 2 (q2)
        Point("hex_h4_q4", {**h4, **P2Q4, **HEX, **LOOSE}, solver),
        Point("hex_h4_q2", {**h4, **P2Q2, **HEX, **LOOSE}, solver),
        Point("hex_h2_q4", {"mesh_size_mm": 2.0, **P2Q4, **BENDING_STEPS, **HEX, **LOOSE}, solver),
        # the graded zones at the clamp and the tip: the axial size at the two singular planes
        Point("graded_h4_q2_axial12", {**h4, **P2Q2, **LOOSE, "mesh": {**ZONES1, "axial_size_factor": 3.0}},
              solver),
        Point("graded_h4_q2", {**h4, **P2Q2, **LOOSE, "mesh": ZONES1}, solver),
        Point("graded_h4_q2_zone2", {**h4, **P2Q2, **LOOSE, "mesh": ZONES2}, solver),
        Point("graded_h2_q2", {"mesh_size_mm": 2.0, **P2Q2, **BENDING_STEPS, **LOOSE, "mesh": ZONES2}, solver),
    )


# The uniform grid of the first bending references (4 mm across, 8 mm along, no zones), and the
# graded grid of the references now: 6 mm across, 12 mm along the middle, the first and the last
# 1 mm of the bending segment (the clamp's and the stiff tip's singular planes) in one element
# along the axis, so refine = 2, 3 make them 0.5 and 0.33 mm there (10,449 / 74,343 / 240,933 DOFs).
BENDING_GRID = {"mesh_size_mm": 4.0, **P2Q4, **REFERENCE_STEPS}
GRADED_ZONES = {"root_zone_mm": 1.0, "tip_zone_mm": 1.0, "zone_size_factor": 1.0 / 6.0, "axial_size_factor": 2.0}
GRADED_GRID = {"mesh_size_mm": 6.0, **P2Q4, **REFERENCE_STEPS, "mesh": GRADED_ZONES}
BENDING_WHY = ("refine = 3 of the graded grid (240,933 DOFs) takes about 40 s per Newton iteration on 2 ranks "
               "(measured on its first steps), and its first step needed steps of 0.005 instead of 0.01: the path "
               "to 185 deg is some 5-8 h, more than a session of this machine.  It is this family's extra level "
               "(--levels 1 2 3, resumable from its checkpoint), read wherever it has finished.  Until then the 10 "
               "mm segment on the same grid observes the order at refine 1, 2, 3; GAMG does not converge on the "
               "actuator (results/scaling)")
BLOCK_WHY = ("refine = 3 of the graded grid is some 2.6e5 DOFs with the block (the free actuator's alone: 240,933, "
             "45 s and 7.3 GB per MUMPS factorization on 2 ranks, measured, fem.linear_probe); its path to 100 kPa "
             "would take some 2.5 h.  The 10 mm segment on the same grid observes the order at refine 1, 2, 3; "
             "GAMG does not converge on the actuator (results/scaling)")
STOP_40KPA = '[[stop]]\nqoi = "pressure_kPa"\nabove = 39.999\n'
# The first order study: a 10 mm segment with the same section, on the uniform grid
SHORT = OrderStudy(
    case="cases/bending/8-10-16_dragon_skin_10_free.toml", name="bending_short_segment",
    overlay=f'[geometry]\nlength_mm = 10.0\n\n{STOP_40KPA}', key="angle_deg_at_40kPa", qois=short_qois,
    grid=BENDING_GRID)
SHORT_HEX = dataclasses.replace(SHORT, name="bending_short_segment_hex", fidelity=HEX)
# The order study of the bending references now: the same segment on the graded grid (its 1 mm
# zones at the clamp and at the tip junction, one element along the axis at refine 1).  The whole
# actuator on that grid at refine 3 is 240,933 DOFs at 45 s per factorization, and its path to
# 20 kPa took 119 Newton iterations at refine 2: some 1.6 h.
SHORT_GRADED = dataclasses.replace(SHORT, name="bending_short_segment_graded", grid=GRADED_GRID)

# The cuff families stop at 120 mmHg (the hold and the release retrace the rise).  The cycle's
# 44 equal steps are the cuff scenes' presets' (the cycle plots); the big steps the ladder's.
CUFF_STOP = '[[stop]]\nqoi = "pressure_mmHg"\nabove = 119.999\n'
CUFF_CYCLE_STEPS = {"dt_initial": 0.022727, "dt_min": 1e-4, "dt_max": 0.022727}
# The periodic chamber on a 16 mm grid at refine 1, 2, 3 (3,483 / 22,851 / 71,787 DOFs): the order
# study of the periodic chamber and of Model A (its own 16 mm, so both families share its runs)
PERIODIC_H16 = OrderStudy(case="cases/cuff/periodic_chamber_sylgard184.toml", name="cuff_periodic_h16",
                          overlay=CUFF_STOP, key="inflation_mm_at_120mmHg", qois=cuff_qois,
                          fidelity={"mesh_size_mm": 16.0})
PERIODIC_WHY = ("refine = 3 of the 8 mm grid is 189,219 DOFs (refine 1, 2: 8,883, 59,715), some 40 min on 2 "
                "ranks; the same chamber on a 16 mm grid observes the order at refine 1, 2, 3")
MODEL_A_WHY = ("refine = 3 of the 16 mm grid is about 5e5 P2 DOFs (refine 1, 2: 22,587, 154,875): beyond MUMPS "
               "on this machine for a path of some 100 factorizations, and GAMG does not converge on the cuff "
               "(results/scaling)")
MODEL_B_WHY = ("refine = 3 of the 16 mm grid is some 4.5e5 P2 DOFs, as Model A's: beyond MUMPS on this machine for "
               "a path of some 100 factorizations, and GAMG does not converge on the cuff (results/scaling)")


def _cuff_ladder(baseline_mm: float, big_mm: tuple[int, ...], presets: tuple[str, ...]) -> tuple[Point, ...]:
    """A cuff family's ladder: ``baseline`` (the cycle's 44 steps at ``baseline_mm``, q2, the scene's
    own solver), its own ``presets``, and the big steps with the new solver at each of
    ``big_mm``."""
    return (Point("baseline", {"mesh_size_mm": baseline_mm, **P2Q2, **CUFF_CYCLE_STEPS}),
            *(Point(name, preset=name) for name in presets),
            *(Point(f"h{h}_q2_big", {"mesh_size_mm": float(h), **P2Q2, **CUFF_BIG_STEPS, **LOOSE}, NEW_SOLVER)
              for h in big_mm))

FAMILIES: dict[str, Family] = {
    # The references on the graded grid, at the order observed on it (the 10 mm segment at
    # refine 1, 2, 3); the first order study (the same segment, uniform grid) and its hexahedral
    # twin stay as cross-checks
    "bending_free": Family(
        case="cases/bending/8-10-16_dragon_skin_10_free.toml", key="p180_kPa", qois=free_qois,
        grid=GRADED_GRID, overlay="", ladder=_bending_ladder(FREE_SOLVER),
        reference_solver=TIGHT, levels=(1, 2), order_study=SHORT_GRADED, why_levels=BENDING_WHY,
        cross_checks=(SHORT, SHORT_HEX), extra_levels=(3,)),
    # The free family's graded grid and order study, the same runs (the first reference, on the
    # uniform grid, is in docs/fidelity.md; the graded one gives its block force to 0.03 %)
    "bending_block": Family(
        case="cases/bending/8-10-16_dragon_skin_10_block.toml", key="block_force_N_at_75kPa", qois=block_qois,
        grid=GRADED_GRID,
        overlay='[[stop]]\nqoi = "block_force_N"\nbelow = 0.0\n\n[[stop]]\nqoi = "pressure_kPa"\nabove = 99.999\n',
        ladder=tuple(p for p in _bending_ladder(NEW_SOLVER)
                     if p.label in ("baseline", "accurate_before", "fast", "accurate", "h4_q2", "h2_q2",
                                    "h4r2_axial8_q2", "graded_h4_q2_axial12", "graded_h4_q2")),
        reference_solver=TIGHT, levels=(1, 2), order_study=SHORT_GRADED, why_levels=BLOCK_WHY, extra_levels=(3,)),
    "cuff_chamber": Family(
        case="cases/cuff/base_cycle.toml", key="inflation_mm_at_120mmHg", qois=cuff_qois,
        grid={"mesh_size_mm": 8.0, **P2Q4, **CUFF_BIG_STEPS}, overlay=CUFF_STOP,
        ladder=_cuff_ladder(4.0, (8, 6, 4), ("fast", "accurate")),
        reference_solver={"rtol": 1e-9}),
    # One inner chamber of the row (the reduced model of Model B): the cuff chamber's grid and
    # ladder, two levels at the order study's order; its scenes run the coarse preset (8 mm, the
    # cycle's 44 steps), kept as baseline.
    "cuff_periodic": Family(
        case="cases/cuff/periodic_chamber_sylgard184.toml", key="inflation_mm_at_120mmHg", qois=cuff_qois,
        grid={"mesh_size_mm": 8.0, **P2Q4, **CUFF_BIG_STEPS}, overlay=CUFF_STOP,
        ladder=_cuff_ladder(8.0, (8, 4), ("fast", "accurate")),
        reference_solver={"rtol": 1e-9}, levels=(1, 2), order_study=PERIODIC_H16, why_levels=PERIODIC_WHY),
    # The six-chamber cuff, Model A (quarter): two levels of a 16 mm grid, the order from the
    # periodic chamber on the same grid (the same layers and the same chamber section).
    "cuff_modelA": Family(
        case="cases/cuff/cuffA_sylgard184.toml", key="inflation_mm_at_120mmHg", qois=cuff_qois,
        grid={"mesh_size_mm": 16.0, **P2Q4, **CUFF_BIG_STEPS}, overlay=CUFF_STOP,
        ladder=_cuff_ladder(8.0, (16, 8), ()),
        reference_solver={"rtol": 1e-9}, levels=(1, 2), order_study=PERIODIC_H16, why_levels=MODEL_A_WHY),
    # Model B (separate chambers, one inlet each; Model A's chambers without the channels that
    # join them): Model A's grid and order; the periodic chamber is its reduced model.  The 8 mm
    # grid with the big steps is left out: on Model A it cost 1.04x the baseline for the same answer.
    "cuff_modelB": Family(
        case="cases/cuff/cuffB_sylgard184.toml", key="inflation_mm_at_120mmHg", qois=cuff_qois,
        grid={"mesh_size_mm": 16.0, **P2Q4, **CUFF_BIG_STEPS}, overlay=CUFF_STOP,
        ladder=_cuff_ladder(8.0, (16,), ()),
        reference_solver={"rtol": 1e-9}, levels=(1, 2), order_study=PERIODIC_H16, why_levels=MODEL_B_WHY),
}
LEVELS = (1, 2, 3)


# ------------------------------------------------------------------------------------------
# Richardson extrapolation
# ------------------------------------------------------------------------------------------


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


# ------------------------------------------------------------------------------------------
# Scenes, runs, records
# ------------------------------------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, dict):  # an inline table (a fidelity's mesh keys)
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def overlay(case: str, extra: str, name: str, fidelity: dict[str, Any] | None, solver: dict[str, Any],
            geometry: dict[str, Any] | None = None) -> str:
    """The TOML of one point: the case, the family's ``extra`` TOML, [geometry], [fidelity.point],
    [solver] (a table only where it has keys)."""
    text = f'[scene]\nextends = "{Path(case).resolve()}"\nname = "{name}"\n\n{extra}'
    for header, table in (("geometry", geometry), ("fidelity.point", fidelity), ("solver", solver)):
        if table:
            text += f"\n[{header}]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in table.items())
    return text


def jobs(family: str, fam: Family, out: Path) -> list[tuple[str, Path, Path, str]]:
    """(label, scene file, run folder, fidelity) of the reference levels, the order study's
    levels (``order_r1``..: shared by the families that borrow it) and the ladder."""
    made = []

    def add(group: str, label: str, text: str, fid_name: str) -> None:
        path = out / "scenes" / group / f"{label}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        made.append((label, path, out / "runs" / group / label, fid_name))

    for r in fam.levels:
        add(family, f"reference_r{r}", overlay(fam.case, fam.overlay, f"{family}_reference_r{r}",
                                               {**fam.grid, "refine": r}, fam.reference_solver), "point")
    studies = [("order", fam.order_study)] if fam.order_study is not None else []
    studies += [(f"cross_{st.name}", st) for st in fam.cross_checks]
    for prefix, st in studies:
        for r in LEVELS:
            add(st.name, f"{prefix}_r{r}", overlay(st.case, st.overlay, f"{st.name}_r{r}",
                                                   {**(st.grid or fam.grid), **st.fidelity, "refine": r},
                                                   fam.reference_solver),
                "point")
    for pt in fam.ladder:
        add(family, pt.label, overlay(fam.case, fam.overlay, f"{family}_{pt.label}",
                                      None if pt.preset else pt.fidelity, pt.solver, pt.geometry),
            pt.preset or "point")
    return made


def finished_levels(family: str, fam: Family, out: Path) -> tuple[int, ...]:
    """The family's levels and those of its ``extra_levels`` whose run folder holds a finished run
    of the very scene (``studies.runner.load_record``)."""
    from .runner import load_record

    extra = dataclasses.replace(fam, levels=fam.extra_levels, ladder=(), order_study=None, cross_checks=())
    done = [lv for lv, (_, scene, folder, fid) in zip(fam.extra_levels, jobs(family, extra, out))
            if (rec := load_record(scene, folder, fid)) and rec.get("status") in ("completed", "stopped")]
    return tuple(sorted({*fam.levels, *done}))


def row_qois(label: str, fam: Family) -> Callable[[list[dict[str, Any]]], dict[str, float | None]]:
    """The quantities a run's history is read for: an order-study or cross-check level reads its
    study's (a block family's order study is a free segment, with no block force), the
    reference levels and the ladder the family's."""
    if label.startswith("order_") and fam.order_study is not None:
        return fam.order_study.qois
    for st in fam.cross_checks:
        if label.startswith(f"cross_{st.name}_"):
            return st.qois
    return fam.qois


def record(label: str, rec: dict[str, Any], fam: Family, side: dict[str, Any] | None) -> dict[str, Any]:
    hist = rec.get("history", [])
    its = [s.get("newton_iterations", 0) for s in hist]
    row: dict[str, Any] = {
        "label": label, "status": rec.get("status", rec.get("error")), "wall_s": round(rec["wall_s"], 2),
        "solve_s": rec.get("solve_s"), "dofs": rec.get("dofs"), "ranks": rec.get("ranks"),
        "newton_iterations": rec.get("newton_iterations"), "steps": rec.get("steps"),
        "median_newton_per_step": statistics.median(its) if its else None,
        **(row_qois(label, fam)(hist) if hist else {}),
    }
    if side is not None:
        fid = side.get("fidelity", {})
        row.update(fidelity={k: fid.get(k) for k in ("name", "mesh_size_mm", "refine", "degree", "quadrature_degree",
                                                      "formulation", "dt_initial", "dt_max")},
                   solver={k: side["solver"]["spec"].get(k)
                           for k in ("rtol", "jacobian_reuse_ratio", "easy_iterations")},
                   # the axial grid the point meshed (the geometry with the fidelity's own mesh keys)
                   grid={k: side.get("geometry", {}).get(k)
                         for k in ("axial_size_factor", "root_zone_mm", "tip_zone_mm", "zone_size_factor")},
                   peak_memory_MiB=round(side.get("memory", {}).get("peak_rss_MiB_sum", 0.0), 1),
                   failed_steps=side.get("failed_steps"))
    return row


def front(points: list[dict[str, Any]]) -> list[str]:
    """Labels of the points no other point beats in both wall time and error."""
    ok = [p for p in points if isinstance(p.get("error_rel"), float)]
    return [p["label"] for p in sorted(ok, key=lambda p: p["wall_s"])
            if not any(q["wall_s"] <= p["wall_s"] and q["error_rel"] < p["error_rel"] or
                       q["wall_s"] < p["wall_s"] and q["error_rel"] <= p["error_rel"] for q in ok)]


def _reference(fam: Family, rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """The family's reference for quantity ``key``: Richardson on its levels, with the order
    observed on them (three levels) or borrowed from the order study (two levels)."""
    refs = [next((r for r in rows if r["label"] == f"reference_r{lv}"), None) for lv in fam.levels]
    values = [r.get(key) if r else None for r in refs]
    if not all(isinstance(v, float) for v in values):
        return {"values": values, "note": "a reference level did not reach the quantity"}
    out: dict[str, Any] = {"levels": list(fam.levels), "values": values, "dofs": [r["dofs"] for r in refs]}
    if len(values) == 3:
        return {**out, **richardson((values[0], values[1], values[2]), (fam.levels[0], fam.levels[1], fam.levels[2]))}
    st = fam.order_study
    order = [next((r for r in rows if r["label"] == f"order_r{lv}"), {}).get(st.key) for lv in LEVELS] if st else []
    study = richardson(tuple(order)) if order and all(isinstance(v, float) for v in order) else {}
    p = study.get("observed_order")
    out["order_study"] = {"name": st.name if st else None, "key": st.key if st else None, "values": order, **study}
    out["why_two_levels"] = fam.why_levels
    if p is None:
        return {**out, **unextrapolated(values[0], values[1], "two levels and no order study: no order")}
    # the order is observed on the order study, not on these two levels: Roache's two-grid factor 3
    return {**out, "observed_order": p, "order_from": st.name,
            **extrapolate(values[0], values[1], fam.levels[1] / fam.levels[0], p, 3.0)}


def cross_check(st: OrderStudy, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """A cross-check's levels, their observed order and Richardson limit (three levels)."""
    pts = [next((r for r in rows if r["label"] == f"cross_{st.name}_r{lv}"), {}) for lv in LEVELS]
    values = [p.get(st.key) for p in pts]
    out: dict[str, Any] = {"name": st.name, "key": st.key, "fidelity": st.fidelity, "values": values,
                           "dofs": [p.get("dofs") for p in pts], "wall_s": [p.get("wall_s") for p in pts],
                           "newton_iterations": [p.get("newton_iterations") for p in pts], "points": pts}
    if all(isinstance(v, float) for v in values):
        out.update(richardson((values[0], values[1], values[2])))
    return out


def analyse(family: str, fam: Family, rows: list[dict[str, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {"family": family, "case": fam.case, "key": fam.key, "levels": list(fam.levels)}
    result["reference"] = _reference(fam, rows, fam.key)
    result["other_quantities"] = {q: _reference(fam, rows, q) for q in fam.qois([]) if q != fam.key}
    f_inf = result["reference"].get("extrapolated")
    ladder = [r for r in rows if not r["label"].startswith(("order_", "cross_"))]
    for r in ladder:
        v = r.get(fam.key)
        r["error_rel"] = abs(v / f_inf - 1.0) if isinstance(v, float) and isinstance(f_inf, float) else None
    result["points"] = ladder
    result["order_study_points"] = [r for r in rows if r["label"].startswith("order_")]
    result["cross_checks"] = [cross_check(st, rows) for st in fam.cross_checks]
    result["front"] = front([r for r in ladder if not r["label"].startswith("reference")])
    base = next((r for r in ladder if r["label"] == "baseline"), None)
    if base and base.get("wall_s"):
        for r in ladder:
            r["wall_vs_baseline"] = round(r["wall_s"] / base["wall_s"], 3)
    return result


def figure(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [p for p in result["points"] if isinstance(p.get("error_rel"), float) and p["error_rel"] > 0]
    fig, ax = plt.subplots(figsize=(7, 5))
    for p in pts:
        ref = p["label"].startswith("reference")
        ax.loglog(p["wall_s"], p["error_rel"], "s" if ref else "o", color="grey" if ref else "C0")
        ax.annotate(p["label"], (p["wall_s"], p["error_rel"]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    fr = [p for p in pts if p["label"] in result["front"]]
    if fr:
        ax.loglog([p["wall_s"] for p in fr], [p["error_rel"] for p in fr], "-", color="C1", label="measured front")
    for name, style in (("baseline", "kx"), ("fast", "r*"), ("accurate", "g*")):
        p = next((q for q in pts if q["label"] == name), None)
        if p:
            ax.loglog(p["wall_s"], p["error_rel"], style, markersize=12, label=name)
    ref = result.get("reference", {})
    if ref.get("error_estimate_rel"):
        ax.axhline(ref["error_estimate_rel"], ls=":", color="grey", label="reference's error estimate")
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel(f"relative error of {result['key']}")
    ax.set_title(f"{result['family']}: error against the extrapolated reference")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt_order(p: float | None) -> str:
    return "none (differences not monotone)" if p is None else f"{p:.2f}"


def summary_md(results: list[dict[str, Any]]) -> str:
    lines = ["# The speed-accuracy trade (make pareto)", ""]
    for res in results:
        ref = res.get("reference", {})
        lines += [f"## {res['family']} ({res['case']}): {res['key']}", ""]
        if "extrapolated" in ref:
            order = f"{ref['observed_order']:.2f}" if ref.get("observed_order") else "none"
            levels = ", ".join(str(r) for r in ref["levels"])
            how = (f"GCI, safety factor {ref['safety_factor']:g}" if "safety_factor" in ref
                   else "the change between the last two levels")
            source = f" (order from {ref['order_from']})" if ref.get("order_from") else ""
            lines += [f"Reference (refine {levels}: {', '.join(f'{v:.5g}' for v in ref['values'])} at "
                      f"{', '.join(f'{d:,}' for d in ref['dofs'])} DOFs): observed order {order}{source}, "
                      f"extrapolated {ref['extrapolated']:.5g}, error estimate ({how}) "
                      f"{100 * ref['error_estimate_rel']:.2f} %.", ""]
        for cc in res.get("cross_checks", []):
            if "extrapolated" in cc:
                lines += [f"Cross-check {cc['name']} ({cc['fidelity']}; refine 1, 2, 3: "
                          f"{', '.join(f'{v:.5g}' for v in cc['values'])} at "
                          f"{', '.join(f'{d:,}' for d in cc['dofs'])} DOFs): observed order "
                          f"{_fmt_order(cc['observed_order'])}, extrapolated {cc['extrapolated']:.5g}, error estimate "
                          f"{100 * cc['error_estimate_rel']:.2f} %.", ""]
        lines += ["| point | front | DOFs | wall s | x baseline | Newton its | median/step | error % |",
                  "|---|---|---|---|---|---|---|---|"]
        for p in res["points"]:
            err = f"{100 * p['error_rel']:.3f}" if isinstance(p.get("error_rel"), float) else "-"
            lines.append(f"| {p['label']} | {'*' if p['label'] in res['front'] else ''} | {p.get('dofs') or '-'} | "
                         f"{p['wall_s']} | {p.get('wall_vs_baseline', '-')} | {p.get('newton_iterations', '-')} | "
                         f"{p.get('median_newton_per_step', '-')} | {err} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.pareto", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/pareto"))
    ap.add_argument("--np", type=int, default=2, help="ranks of every run")
    ap.add_argument("--only", nargs="*", choices=sorted(FAMILIES), help="families to run (default: all)")
    ap.add_argument("--skip-reference", action="store_true", help="the ladder only (errors need the reference)")
    ap.add_argument("--levels", type=int, nargs="+", help="reference levels to run instead of each family's own "
                    "(e.g. 1 2 3: the bending families' third level, hours, resumable: they checkpoint every step)")
    ap.add_argument("--points", nargs="+", help="ladder points, order-study or cross-check levels to run, by label "
                    "or shell pattern (e.g. hex_h4_q4 'cross_*'; default: all)")
    args = ap.parse_args(argv)
    failed = []
    for family in args.only or FAMILIES:
        fam = FAMILIES[family]
        # the family's levels, and a finished extra level (run by --levels 1 2 3) wherever there is one
        fam = dataclasses.replace(fam, levels=tuple(args.levels) if args.levels else finished_levels(family, fam,
                                                                                                      args.out))
        made = jobs(family, fam, args.out)
        if args.points:  # the reference levels stay (--skip-reference drops them)
            made = [m for m in made if m[0].startswith("reference") or any(fnmatch(m[0], p) for p in args.points)]
        if args.skip_reference:
            made = [m for m in made if not m[0].startswith("reference")]
        print(f"{family}: {len(made)} runs", flush=True)
        # the reference levels checkpoint every step: one cut off (a signal, a lost session) resumes
        recs = run_many([(scene, folder, fid) for _, scene, folder, fid in made], workers=1, ranks=args.np,
                        fields=False, checkpoint=lambda folder: folder.name.startswith("reference_"))
        rows = [record(label, rec, fam, read_sidecar(folder)) for (label, _, folder, _), rec in zip(made, recs)]
        failed += [f"{family}/{r['label']}: {r['status']}" for r in rows if r["status"] not in ("completed", "stopped")]
        res = analyse(family, fam, rows)
        (args.out / f"{family}.json").write_text(json.dumps(res, indent=1))
        figure(res, args.out / f"{family}.png")
        print(f"wrote {args.out / (family + '.json')}, {family}.png", flush=True)
    # every family analysed into this folder, not only this invocation's (--only)
    results = [json.loads((args.out / f"{f}.json").read_text()) for f in FAMILIES if (args.out / f"{f}.json").exists()]
    (args.out / "summary.md").write_text(summary_md(results))
    for f in failed:
        print(f"error: {f}", file=sys.stderr)
    print(f"wrote {args.out / 'summary.md'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
