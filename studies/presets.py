"""``make presets``: the bending scenes' fast preset against the fast of before, on all twelve.

``make pareto`` measured the levers on one scene (8-10-16 Dragon Skin 10, free): no chord steps,
the tangent (block) or quadratic (free) predictor and a Newton tolerance of 1e-6 left p180
unchanged to 6 digits and cut the Newton iterations from 505 to 164; the graded zones at the
clamp and the tip cut p180's discretization error from +10.4 % to +4.6 % at the same DOFs
(docs/fidelity.md).  ``cases/bending/base_free.toml`` now carries them, so every bending scene
(free and block) has them.  This study runs each of the twelve shipped bending cases at its fast
fidelity twice in one invocation:

- ``baseline``: the fast of before, whole, as an overlay of the case: its ungraded grid (8 mm
  along the axis everywhere, no zones) and its solver (chord steps at ratio 0.2, the secant
  predictor, Newton rtol 1e-9);
- ``shipped``: the case as shipped.

Each run is its own ``mpirun -n NP python -m fem run``, one at a time (no two runs share the
cores), so each pair's wall-time ratio is measured under the same conditions.  The key number is
the case's own (``studies/cases.py``: p180 for free bending, the largest block force for block
force).  The two runs differ in their grid, so the key numbers differ by the grid's share of the
discretization error (p180 by some -5 %); the solver alone changes them by < 1e-4 (the block
cases at a limit point by ~1e-3).  Writes ``results/pareto/bending_presets.json`` and
``bending_presets.md``; a run folder holding a finished run of the same scene text is read, not
rerun.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

from .cases import CASES, key_number, shipped_cases
from .pareto import overlay
from .pareto_families import OLD_BENDING_SOLVER
from .runner import read_sidecar, run_many

# The fast fidelity of before: the tetrahedral fast_tet (P2 at 4 mm, degree-2 quadrature; the free
# scenes' fast is now serendipity bricks, base_free.toml) with its own Newton tolerance unset (0,
# so the solver's rtol applies) and the ungraded grid (no zones; 8 mm along).
BASELINE_FIDELITY = ('like = "fast_tet"\nnewton_rtol = 0.0\n'
                     "mesh = { root_zone_mm = 0.0, tip_zone_mm = 0.0, axial_size_factor = 2.0 }\n")


def bending_cases() -> list[str]:
    return [c for c in shipped_cases() if c.startswith("bending/")]


def baseline_text(case: str) -> str:
    """The overlay of ``case`` with the fast fidelity and the solver of before."""
    name = Path(case).name
    text = overlay(str(CASES / f"{case}.toml"), "", f"{name}_baseline", None, OLD_BENDING_SOLVER)
    return text + "\n[fidelity.fast]\n" + BASELINE_FIDELITY


def row(case: str, label: str, rec: dict[str, Any], side: dict[str, Any] | None) -> dict[str, Any]:
    """One run: its key number, wall time (the whole process), Newton iterations (all, the failed
    step attempts' included) and those of the accepted steps (total, median per step)."""
    hist = rec.get("history", [])
    its = [s.get("newton_iterations", 0) for s in hist]
    return {"case": case, "run": label, "status": rec.get("status", rec.get("error")),
            "key": key_number(case, hist), "wall_s": round(rec["wall_s"], 2), "dofs": rec.get("dofs"),
            "ranks": rec.get("ranks"), "steps": len(hist), "failed_steps": (side or {}).get("failed_steps"),
            "newton_iterations": rec.get("newton_iterations"), "accepted_newton_iterations": sum(its),
            "median_newton_per_step": statistics.median(its) if its else None}


def compare(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per case: the two runs' key numbers, their relative difference and the ratios."""
    out = []
    for case in dict.fromkeys(r["case"] for r in rows):
        b = next(r for r in rows if r["case"] == case and r["run"] == "baseline")
        s = next(r for r in rows if r["case"] == case and r["run"] == "shipped")
        diff = s["key"] / b["key"] - 1.0 if isinstance(b["key"], float) and isinstance(s["key"], float) else None
        out.append({"case": case, "baseline": b, "shipped": s, "key_rel_diff": diff,
                    "newton_ratio": round(s["newton_iterations"] / b["newton_iterations"], 3)
                    if b["newton_iterations"] else None,
                    "wall_ratio": round(s["wall_s"] / b["wall_s"], 3) if b["wall_s"] else None})
    return out


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def table(lines: list[dict[str, Any]], ranks: int) -> str:
    head = (f"# The bending scenes' fast fidelity, before (baseline: its grid and solver) and as shipped, "
            f"{ranks} ranks\n\n"
            "Key number: p180 (kPa) of a free case, the largest block force (N) of a block case.  "
            "Newton: all iterations (failed step attempts included) / median per accepted step; "
            "failed: the step attempts cut.\n\n"
            "| case | key, baseline | key, shipped | difference | Newton, baseline | Newton, shipped | "
            "failed | wall s, baseline | wall s, shipped | wall ratio |\n"
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n")
    body = ""
    for c in lines:
        b, s = c["baseline"], c["shipped"]
        status = "" if b["status"] == s["status"] == "completed" else f" ({b['status']} / {s['status']})"
        body += (f"| {c['case'].removeprefix('bending/')}{status} | {_fmt(b['key'], '.4f')} | "
                 f"{_fmt(s['key'], '.4f')} | {_fmt(c['key_rel_diff'], '+.1e')} | "
                 f"{b['newton_iterations']} / {_fmt(b['median_newton_per_step'], 'g')} | "
                 f"{s['newton_iterations']} / {_fmt(s['median_newton_per_step'], 'g')} | "
                 f"{b['failed_steps']} / {s['failed_steps']} | {b['wall_s']:.1f} | "
                 f"{s['wall_s']:.1f} | {_fmt(c['wall_ratio'], '.2f')} |\n")
    walls = [c["wall_ratio"] for c in lines if c["wall_ratio"]]
    its = [c["newton_ratio"] for c in lines if c["newton_ratio"]]
    tail = (f"\nMedian ratio shipped / baseline: wall {statistics.median(walls):.2f}, Newton iterations "
            f"{statistics.median(its):.2f}.\n") if walls and its else ""
    return head + body + tail


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.presets", description=__doc__.splitlines()[0])
    ap.add_argument("--np", type=int, default=2, help="MPI ranks per run (the runs go one at a time)")
    ap.add_argument("--out", type=Path, default=Path("results/pareto"))
    ap.add_argument("--only", nargs="*", default=None, help="cases to run (paths under cases/ without .toml)")
    args = ap.parse_args(argv)
    cases = args.only or bending_cases()
    unknown = sorted(set(cases) - set(bending_cases()))
    if unknown:
        print(f"error: --only {unknown[0]}: not a shipped bending case", file=sys.stderr)
        return 2
    scenes = args.out / "scenes" / "bending_presets"
    scenes.mkdir(parents=True, exist_ok=True)
    jobs, labels = [], []
    for case in cases:
        name = Path(case).name
        path = scenes / f"{name}_baseline.toml"
        path.write_text(baseline_text(case))
        jobs += [(path, args.out / "runs" / "bending_presets" / f"{name}_baseline", "fast"),
                 (CASES / f"{case}.toml", args.out / "runs" / "bending_presets" / f"{name}_shipped", "fast")]
        labels += [(case, "baseline"), (case, "shipped")]
    recs = run_many(jobs, workers=1, ranks=args.np, fields=False)
    # the sidecar of the run each record reports (studies.runner.written_folder)
    rows = [row(case, label, rec, read_sidecar(Path(rec.get("folder", job[1]))))
            for (case, label), rec, job in zip(labels, recs, jobs)]
    lines = compare(rows)
    (args.out / "bending_presets.json").write_text(json.dumps({"ranks": args.np, "cases": lines}, indent=1) + "\n")
    md = table(lines, args.np)
    (args.out / "bending_presets.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
