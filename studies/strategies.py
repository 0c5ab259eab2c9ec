"""``make strategies``: what each solution strategy costs against plain load stepping on the
same scene, measured in one invocation (docs/stability.md, "What each strategy costs").

Each comparison is one scene run with its baseline (``continuation = "load"``, nothing else
asked) and with each strategy as an overlay, one after another on one rank, so the wall times
share the machine's state.  A strategy that passes where load stepping stops (a limit point, an
unstable band) is compared on the path both can follow where one exists, and its own end is
reported beside the baseline's "incomplete".  Per run: status, steps, Newton iterations, wall
and solve time, the end state's key quantity, and the ratios to the baseline's iterations and
solve time.  Writes ``results/strategies/summary.json`` and ``summary.md``.

``--quick`` runs the tube comparison only (the test of this pipeline).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .runner import run_many
from .sweep import derived_scene

CASES = Path(__file__).resolve().parents[1] / "cases"


@dataclass(frozen=True)
class Comparison:
    """One scene, its baseline overlay and the strategies' overlays (TOML bodies)."""

    name: str
    scene: str  # relative to cases/
    fidelity: str
    quantity: str  # the end state's key quantity, from the history's last step
    baseline: str  # the overlay of the baseline only (often empty: the scene as shipped)
    variants: dict[str, str]
    what: str
    common: str = ""  # the overlay of every run (a stop criterion)
    baseline_name: str = "load"
    how: str = "last"  # the key quantity at the path's end, or its "max" over the path


COMPARISONS = [
    Comparison("tube", "tube_neohooke.toml", "fast", "inner_radius_mm", "", {
        "arc_length": '[solver]\ncontinuation = "arc_length"\n',
        "load + tangent eigenvalues (2)": "[solver]\nstability_eigenvalues = 2\n",
        "load + viscous regularization armed (eta0 1e-2)": "[solver]\nstabilization_viscosity_MPa_s = 1e-2\n",
    }, "neo-Hookean tube to 45 kPa: no limit point, every strategy ends on the same state"),
    Comparison("sphere_limit", "sphere_pressure_limit.toml", "fast", "pressure_kPa", "", {
        "arc_length, stop at r = 21 mm": ('[solver]\ncontinuation = "arc_length"\n\n'
                                          '[[stop]]\nqoi = "inner_radius_mm"\nabove = 21.0\n'),
    }, "thick sphere asked to 90 kPa, past its 81.3 kPa maximum: load stepping stops short"),
    Comparison("sphere_volume", "sphere_volume.toml", "fast", "pressure_kPa", "", {
                   "arc_length on the pressure path, stop at r = 21 mm": (
                       '[[pressure]]\nsurfaces = ["inner"]\nunit = "kPa"\npath = [[0.0, 0.0], [1.0, 90.0]]\n\n'
                       '[solver]\ncontinuation = "arc_length"\n'),
               }, "the sphere through its maximum to r = 21 mm: volume control (the baseline here: "
                  "load stepping cannot pass) against arc length",
               common='[[stop]]\nqoi = "inner_radius_mm"\nabove = 21.0\n', baseline_name="volume"),
    Comparison("a10_chamber", "cuff/chamber_a10.toml", "coarse", "inflation_mm",
               '[solver]\nstabilization_viscosity_MPa_s = 0.0\n', {
                   "viscous regularization (eta0 1e-2, the shipped scene)": "",
               }, "A10 cuff chamber, 0-120-0 mmHg: load stepping fails in the unstable band", how="max"),
    Comparison("ecoflex_block", "bending/8-10-16_ecoflex_0030_block.toml", "fast", "block_force_N", "", {
        "arc_length, stop at 90 deg": ('[solver]\ncontinuation = "arc_length"\n\n'
                                       '[[stop]]\nqoi = "tip_angle_deg"\nabove = 90.0\n'),
    }, "EcoFlex 8-10-16 block force (half model): load stepping stops at the in-plane limit point"),
    Comparison("ecoflex_14_block", "bending/8-14-16_ecoflex_0030_block.toml", "fast", "block_force_N", "", {
        "arc_length, stop at 90 deg": ('[solver]\ncontinuation = "arc_length"\n\n'
                                       '[[stop]]\nqoi = "tip_angle_deg"\nabove = 90.0\n'),
    }, "EcoFlex 8-14-16 block force (half model): load stepping stops short of its path's end"),
]


def run_comparison(c: Comparison, out: Path) -> dict[str, Any]:
    """The baseline and every variant of ``c``, one at a time; their rows with the ratios."""
    base = CASES / c.scene
    names = [f"{c.baseline_name} (baseline)", *c.variants]
    bodies = [c.baseline, *c.variants.values()]
    scenes = [derived_scene(out / "scenes" / f"{c.name}_{i}.toml", [base], c.common + "\n" + b,
                            f"studies.strategies: {c.name}, {n}") for i, (n, b) in enumerate(zip(names, bodies))]
    recs = run_many([(s, out / "runs" / s.stem, c.fidelity) for s in scenes], workers=1, fields=False)
    rows = []
    for n, s, rec in zip(names, scenes, recs):
        h = rec.get("history", [])
        rows.append({"strategy": n, "scene": str(s), "status": rec.get("status", rec.get("error")),
                     "message": rec.get("message", ""), "steps": rec.get("steps"),
                     "newton_iterations": rec.get("newton_iterations"), "wall_s": rec["wall_s"],
                     "solve_s": rec.get("solve_s"), "dofs": rec.get("dofs"), "ranks": rec.get("ranks"),
                     "git_commit": rec.get("git_commit"),
                     "end": {k: h[-1][k] for k in ("t", c.quantity, "pressure_kPa") if h and k in h[-1]},
                     f"{c.quantity}_{c.how}": (max(r[c.quantity] for r in h) if c.how == "max" else h[-1][c.quantity])
                     if h else None})
    b = rows[0]
    for r in rows:
        for key, ratio in (("newton_iterations", "iterations_ratio"), ("solve_s", "solve_time_ratio")):
            r[ratio] = r[key] / b[key] if r.get(key) and b.get(key) else None
    return {"comparison": c.name, "what": c.what, "scene": c.scene, "fidelity": c.fidelity,
            "quantity": c.quantity, "how": c.how, "runs": rows}


def _fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def table(results: list[dict[str, Any]]) -> str:
    lines = ["| scene | strategy | status | steps | Newton its | solve (s) | its / baseline | solve / baseline "
             "| end | key quantity |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for res in results:
        key = f"{res['quantity']}_{res['how']}"
        for r in res["runs"]:
            end = ", ".join(f"{k} {v:.6g}" for k, v in r["end"].items())
            end += f" | {key} {r[key]:.6g}" if r[key] is not None else " | -"
            lines.append(f"| {res['comparison']} ({res['fidelity']}) | {r['strategy']} | {r['status']} | "
                         f"{_fmt(r['steps'], 'd')} | {_fmt(r['newton_iterations'], 'd')} | "
                         f"{_fmt(r['solve_s'], '.1f')} | "
                         f"{_fmt(r['iterations_ratio'], '.2f')} | {_fmt(r['solve_time_ratio'], '.2f')} | {end} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.strategies", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the tube comparison only")
    ap.add_argument("--only", default="", help="comma-separated comparison names")
    ap.add_argument("--out", type=Path, default=Path("results/strategies"))
    args = ap.parse_args(argv)
    only = {s for s in args.only.split(",") if s} or ({"tube"} if args.quick else set())
    unknown = only - {c.name for c in COMPARISONS}
    if unknown:
        print(f"error: --only: no comparison {sorted(unknown)[0]!r}", file=sys.stderr)
        return 2
    results = []
    for c in COMPARISONS:
        if only and c.name not in only:
            continue
        print(f"strategies: {c.name} ({c.fidelity}): {1 + len(c.variants)} runs", flush=True)
        results.append(run_comparison(c, args.out))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps({
        "note": "each comparison's runs one after another on one rank in this invocation; ratios to its baseline",
        "comparisons": results}, indent=1))
    (args.out / "summary.md").write_text("# What each strategy costs against load stepping\n\n" + table(results))
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
