"""``make pareto``'s scene families as data: each family's case, key quantity, level-1 grid of
its reference, order study and ladder of fidelities (``studies.pareto`` runs them).

The grids, solver settings and the reasons a family stops at two levels are kept here with their
measured figures, so that a change of a family is a change of this file only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .pareto_qois import block_qois, cuff_qois, free_qois, short_qois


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
class Target:
    """A goal of issue 13 for one ladder point (a preset) of a family, each bound optional: the
    error against the extrapolated reference, the wall time, the wall time against ``baseline``
    run in the same invocation, the median Newton iterations per accepted step."""

    point: str
    max_error_rel: float | None = None
    max_wall_s: float | None = None
    max_vs_baseline: float | None = None
    max_median_newton: float | None = None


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
    targets: tuple[Target, ...] = ()  # checked by the study, reported in summary.md
    # TOML the reference levels add to ``overlay`` (an earlier stop: a level need not walk past
    # the loads its quantities are read at)
    reference_overlay: str = ""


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
# the 20-node serendipity brick on the same grid boxes: no face or cell nodes, about half Q2's DOFs
SERENDIPITY = {"cell": "hexahedron", "element": "serendipity"}
CUFF_BIG_STEPS = {"dt_initial": 0.1, "dt_min": 1e-4, "dt_max": 0.25}  # of the 37 s cycle
# The periodic chamber's references start where the step control lands from 0.1 after seven failed
# attempts at refine 1, 2 and 3 alike (0.1 / 2^7; the 1 mm top layer stiffens as a membrane only
# once it has deflected).  The accepted steps are the same: refine 1, 2 gave the same states to
# 1e-13 mm in 112 and 127 Newton iterations instead of 185 and 239 (docs/fidelity.md).
PERIODIC_REFERENCE_START = {"dt_initial": 0.1 / 2**7}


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
        # fewer elements along the middle than fast (about 15.5 mm), the same zones: a cheaper fast
        # once the three-level reference left fast's error (+1.5 %) room under its 3 % target
        Point("graded_h4_q2_axial16", {**h4, **P2Q2, **LOOSE, "mesh": {**ZONES1, "axial_size_factor": 4.0}},
              solver),
        Point("graded_h4_q2_zone2", {**h4, **P2Q2, **LOOSE, "mesh": ZONES2}, solver),
        Point("graded_h2_q2", {"mesh_size_mm": 2.0, **P2Q2, **BENDING_STEPS, **LOOSE, "mesh": ZONES2}, solver),
        # serendipity bricks on the graded grids, 3 x 3 x 3 Gauss points: the reference's grid (6 mm
        # across, 12 mm along), fast's (4 mm, 12 mm), accurate's (4 mm, 8 mm), and 6 mm across with
        # about 15.5 mm along; the reduced 2 x 2 x 2 rule (the 20-node brick's usual one) on fast's grid
        Point("ser_h6_q4", {"mesh_size_mm": 6.0, **P2Q4, **BENDING_STEPS, **SERENDIPITY, **LOOSE,
                            "mesh": {**ZONES1, "zone_size_factor": 1.0 / 6.0, "axial_size_factor": 2.0}}, solver),
        Point("ser_h6_q4_axial16", {"mesh_size_mm": 6.0, **P2Q4, **BENDING_STEPS, **SERENDIPITY, **LOOSE,
                                    "mesh": {**ZONES1, "zone_size_factor": 1.0 / 6.0, "axial_size_factor": 8.0 / 3.0}},
              solver),
        Point("ser_h4_q4_axial12", {**h4, **P2Q4, **SERENDIPITY, **LOOSE, "mesh": {**ZONES1, "axial_size_factor": 3.0}},
              solver),
        Point("ser_h4_q2_axial12", {**h4, **P2Q2, **SERENDIPITY, **LOOSE, "mesh": {**ZONES1, "axial_size_factor": 3.0}},
              solver),
        Point("ser_h4_q4", {**h4, **P2Q4, **SERENDIPITY, **LOOSE, "mesh": ZONES1}, solver),
    )


# The uniform grid of the first bending references (4 mm across, 8 mm along, no zones), and the
# graded grid of the references now: 6 mm across, 12 mm along the middle, the first and the last
# 1 mm of the bending segment (the clamp's and the stiff tip's singular planes) in two elements
# along the axis (geometry.grid.divisions: an interval of exactly k sizes gets k + 1), so refine =
# 1, 2, 3 make them 0.5, 0.25 and 0.17 mm there (10,449 / 74,343 / 240,933 DOFs).
BENDING_GRID = {"mesh_size_mm": 4.0, **P2Q4, **REFERENCE_STEPS}
GRADED_ZONES = {"root_zone_mm": 1.0, "tip_zone_mm": 1.0, "zone_size_factor": 1.0 / 6.0, "axial_size_factor": 2.0}
GRADED_GRID = {"mesh_size_mm": 6.0, **P2Q4, **REFERENCE_STEPS, "mesh": GRADED_ZONES}
BENDING_WHY = ("refine = 3 of the graded grid (240,933 DOFs) takes about 40 s per Newton iteration on 2 ranks "
               "and its first step needed steps of 0.005 instead of 0.01: its path to 185 deg took 61 steps, 500 "
               "Newton iterations and 6.17 h, over four processes.  It is this family's extra level "
               "(--levels 1 2 3, resumable from its checkpoint), read wherever it has finished, and recorded "
               "(studies/pareto_records.toml, used while refine 1 and 2 reproduce the record's).  Without it the 10 "
               "mm segment on the same grid observes the order at refine 1, 2, 3; GAMG does not converge on the "
               "actuator (results/scaling)")
BLOCK_WHY = ("refine = 3 of the graded grid is 265,683 DOFs with the block: 222 Newton iterations in 30 steps, "
             "2.92 h of stepping on 2 ranks (39-40 s per iteration, 9.6 GB), measured: it is this family's extra "
             "level (--levels 1 2 3, resumable from its checkpoint), which make pareto reads once it has finished, or "
             "from its record (studies/pareto_records.toml) while refine 1 and 2 reproduce the record's.  "
             "It gave 1.1153 N at 75 kPa: the force fell 0.10 % from refine 1 to 2 and 0.37 % from 2 to 3, no "
             "order, 0.33 % below this two-level limit and outside its bar; the deflection converged at 1.41 to "
             "5.3055 mm, inside this bar.  The force's error by parts of the grid (studies/term_orders.py, each "
             "part refined alone): 1.1061 N, estimate 1.31 %, the thin layers and the axial intervals at order "
             "0.95 and 0.90 against the spans' 3.3 (docs/fidelity.md).  The 10 mm segment on the same grid "
             "observes the order at refine 1, 2, 3; GAMG does not converge on the actuator (results/scaling)")
# The block references' first step: the free actuator's refine 3 failed its first step of 0.01
# and took 0.005 (BENDING_WHY); at refine 3 a failed attempt costs some 10 factorizations of 45 s.
BLOCK_REFERENCE_START = {"dt_initial": 0.005}
# The block references stop past 75 kPa (their quantities are read at 25 and 75 kPa; the quadratic
# reader needs a sample beyond 75): the last quarter of the path to 100 kPa, which at refine 3 is
# some 1.5 h.  At refine 1 and 2 the smaller first step's extra steps cost what the stop saves (98
# and 175 Newton iterations, against 98 and 169 to 100 kPa from 0.01; the same forces to 1e-5 N).
BLOCK_REFERENCE_STOP = '\n[[stop]]\nqoi = "pressure_kPa"\nabove = 76.5\n'
STOP_40KPA = '[[stop]]\nqoi = "pressure_kPa"\nabove = 39.999\n'
# The first order study: a 10 mm segment with the same section, on the uniform grid
SHORT = OrderStudy(
    case="cases/bending/8-10-16_dragon_skin_10_free.toml", name="bending_short_segment",
    overlay=f'[geometry]\nlength_mm = 10.0\n\n{STOP_40KPA}', key="angle_deg_at_40kPa", qois=short_qois,
    grid=BENDING_GRID)
SHORT_HEX = dataclasses.replace(SHORT, name="bending_short_segment_hex", fidelity=HEX)
# The order study of the bending references now: the same segment on the graded grid (its 1 mm
# zones at the clamp and at the tip junction, two elements along the axis at refine 1).  The whole
# actuator on that grid at refine 3 is 240,933 DOFs at 45 s per factorization, and its path to
# 20 kPa took 119 Newton iterations at refine 2: some 1.6 h.
SHORT_GRADED = dataclasses.replace(SHORT, name="bending_short_segment_graded", grid=GRADED_GRID)

# The cuff families stop at 120 mmHg (the hold and the release retrace the rise).  The cycle's
# 44 equal steps are the cuff scenes' presets' (the cycle plots); the big steps the ladder's.
CUFF_STOP = '[[stop]]\nqoi = "pressure_mmHg"\nabove = 119.999\n'
CUFF_CYCLE_STEPS = {"dt_initial": 0.022727, "dt_min": 1e-4, "dt_max": 0.022727}
# Models A and B's level-1 grid: 16 mm in plane, one element through each layer
CUFF_H16_GRID = {"mesh_size_mm": 16.0, **P2Q4, **CUFF_BIG_STEPS}
# The periodic chamber on that grid at refine 1, 2, 3 (3,483 / 22,851 / 71,787 DOFs): the order
# study of Models A and B (the families share its runs), and the periodic chamber's cross-check of
# its own three levels on the 8 mm grid.  Its own grid, so that every family writes the same runs
# (the periodic chamber's references start smaller; the study as measured).
PERIODIC_H16 = OrderStudy(case="cases/cuff/periodic_chamber_sylgard184.toml", name="cuff_periodic_h16",
                          overlay=CUFF_STOP, key="inflation_mm_at_120mmHg", qois=cuff_qois, grid=CUFF_H16_GRID)
MODEL_A_WHY = ("refine = 3 of the 16 mm grid is about 5e5 P2 DOFs (refine 1, 2: 22,587, 154,875): beyond MUMPS "
               "on this machine for a path of some 250 factorizations (refine 2 took 257 Newton iterations), and "
               "GAMG does not converge on the cuff (results/scaling).  BDDC does: the cuff chamber at 506,085 DOFs "
               "took about 60 s per Newton iteration on 2 ranks (the 0.8 mm showcase, docs/cluster.md), some 4 h "
               "for this path: not run")
MODEL_B_WHY = ("refine = 3 of the 16 mm grid is some 4.5e5 P2 DOFs, as Model A's: beyond MUMPS on this machine for "
               "a path of some 250 factorizations (refine 2 took 242 Newton iterations); BDDC, some 4 h as for "
               "Model A: not run")


CUFF_WHY = ("refine = 3 (170,733 DOFs) is this family's extra level (--levels 1 2 3, resumable from its checkpoint), "
            "read wherever it has finished, and recorded (studies/pareto_records.toml, its run on a35b1fe, used while "
            "refine 1 and 2 reproduce the record's).  Run again on 9091545 it failed 7 attempts of its first step of "
            "0.1 of the cycle (its refine 1 and 2 failed 9 and 11 in all) and took 0.46 h for 7 steps to 1.2 mmHg "
            "at 11.6 s per Newton iteration, some 2.4 h more by its pace: stopped")


def _cuff_ladder(baseline_mm: float, big_mm: tuple[int, ...], presets: tuple[str, ...]) -> tuple[Point, ...]:
    """A cuff family's ladder: ``baseline`` (the cycle's 44 steps at ``baseline_mm``, q2, the scene's
    own solver), its own ``presets``, and the big steps with the new solver at each of
    ``big_mm``."""
    return (Point("baseline", {"mesh_size_mm": baseline_mm, **P2Q2, **CUFF_CYCLE_STEPS}),
            *(Point(name, preset=name) for name in presets),
            *(Point(f"h{h}_q2_big", {"mesh_size_mm": float(h), **P2Q2, **CUFF_BIG_STEPS, **LOOSE}, NEW_SOLVER)
              for h in big_mm))

# The targets of issue 13 (2 ranks, this machine): free bending's fast within 3 % of the converged
# p180 in 20 s and a third of the baseline's time, accurate within 0.5 % in 2 min; the cuff
# chamber's fast within 2 % in 15 s; a median of 4 Newton iterations per step on the bending scenes.
NEWTON4 = 4.0
FREE_TARGETS = (Target("fast", max_error_rel=0.03, max_wall_s=20.0, max_vs_baseline=1.0 / 3.0,
                       max_median_newton=NEWTON4),
                Target("accurate", max_error_rel=0.005, max_wall_s=120.0, max_median_newton=NEWTON4))
BLOCK_TARGETS = (Target("fast", max_median_newton=NEWTON4), Target("accurate", max_median_newton=NEWTON4))
CUFF_TARGETS = (Target("fast", max_error_rel=0.02, max_wall_s=15.0),)

FAMILIES: dict[str, Family] = {
    # The references on the graded grid, at the order observed on it (the 10 mm segment at
    # refine 1, 2, 3); the first order study (the same segment, uniform grid) and its hexahedral
    # twin stay as cross-checks
    "bending_free": Family(
        case="cases/bending/8-10-16_dragon_skin_10_free.toml", key="p180_kPa", qois=free_qois,
        grid=GRADED_GRID, overlay="", ladder=_bending_ladder(FREE_SOLVER),
        reference_solver=TIGHT, levels=(1, 2), order_study=SHORT_GRADED, why_levels=BENDING_WHY,
        cross_checks=(SHORT, SHORT_HEX), extra_levels=(3,), targets=FREE_TARGETS),
    # The free family's graded grid and order study, the same runs (the first reference, on the
    # uniform grid, is in docs/fidelity.md; the graded one gives its block force to 0.03 %)
    "bending_block": Family(
        case="cases/bending/8-10-16_dragon_skin_10_block.toml", key="block_force_N_at_75kPa", qois=block_qois,
        grid={**GRADED_GRID, **BLOCK_REFERENCE_START}, reference_overlay=BLOCK_REFERENCE_STOP,
        overlay='[[stop]]\nqoi = "block_force_N"\nbelow = 0.0\n\n[[stop]]\nqoi = "pressure_kPa"\nabove = 99.999\n',
        ladder=tuple(p for p in _bending_ladder(NEW_SOLVER)
                     if p.label in ("baseline", "accurate_before", "fast", "accurate", "h4_q2", "h2_q2",
                                    "h4r2_axial8_q2", "graded_h4_q2_axial12", "graded_h4_q2")),
        reference_solver=TIGHT, levels=(1, 2), order_study=SHORT_GRADED, why_levels=BLOCK_WHY, extra_levels=(3,),
        targets=BLOCK_TARGETS),
    "cuff_chamber": Family(
        case="cases/cuff/base_cycle.toml", key="inflation_mm_at_120mmHg", qois=cuff_qois,
        grid={"mesh_size_mm": 8.0, **P2Q4, **CUFF_BIG_STEPS}, overlay=CUFF_STOP,
        ladder=_cuff_ladder(4.0, (8, 6, 4), ("fast", "accurate")),
        reference_solver={"rtol": 1e-9}, levels=(1, 2), extra_levels=(3,), why_levels=CUFF_WHY,
        targets=CUFF_TARGETS),
    # One inner chamber of the row (the reduced model of Model B): the cuff chamber's grid and
    # ladder, three levels (refine 3 is 189,219 DOFs: 55 min on 2 ranks from the first step of 0.1,
    # half of it that step's failed attempts); its scenes run the coarse preset (8 mm, the cycle's
    # 44 steps), kept as baseline.
    "cuff_periodic": Family(
        case="cases/cuff/periodic_chamber_sylgard184.toml", key="inflation_mm_at_120mmHg", qois=cuff_qois,
        grid={"mesh_size_mm": 8.0, **P2Q4, **CUFF_BIG_STEPS, **PERIODIC_REFERENCE_START}, overlay=CUFF_STOP,
        ladder=_cuff_ladder(8.0, (8, 4), ("fast", "accurate")),
        reference_solver={"rtol": 1e-9}, levels=(1, 2, 3), order_study=PERIODIC_H16),
    # The six-chamber cuff, Model A (quarter): two levels of a 16 mm grid, the order from the
    # periodic chamber on the same grid (the same layers and the same chamber section).
    "cuff_modelA": Family(
        case="cases/cuff/cuffA_sylgard184.toml", key="inflation_mm_at_120mmHg", qois=cuff_qois,
        grid=CUFF_H16_GRID, overlay=CUFF_STOP,
        ladder=_cuff_ladder(8.0, (16, 8), ()),
        reference_solver={"rtol": 1e-9}, levels=(1, 2), order_study=PERIODIC_H16, why_levels=MODEL_A_WHY),
    # Model B (separate chambers, one inlet each; Model A's chambers without the channels that
    # join them): Model A's grid and order; the periodic chamber is its reduced model.  The 8 mm
    # grid with the big steps is left out: on Model A it cost 1.04x the baseline for the same answer.
    "cuff_modelB": Family(
        case="cases/cuff/cuffB_sylgard184.toml", key="inflation_mm_at_120mmHg", qois=cuff_qois,
        grid=CUFF_H16_GRID, overlay=CUFF_STOP,
        ladder=_cuff_ladder(8.0, (16,), ()),
        reference_solver={"rtol": 1e-9}, levels=(1, 2), order_study=PERIODIC_H16, why_levels=MODEL_B_WHY),
}
