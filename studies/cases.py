"""``make cases``: every shipped case, run unchanged at its cheapest fidelity, with one key number.

A case is every scene file under ``cases/`` except the bases (``base_*.toml``), which their
children run.  The cheapest fidelity is the one with the largest mesh size.  The key number of
each family:

    tube_*, sphere_*        the last inner radius (mm) and the largest error against the 1D radial
                            reference the scene names
    bending/*_free          p180: the pressure (kPa) at a 180 deg tip angle
    bending/*_block         the largest block force (N)
    cuff/*                  the largest inflation over the cycle (mm); volume control: the last
                            pressure (mmHg); contact: the largest contact force (N); on a leg:
                            the skin's mean pressure under the chamber at the end (kPa)

Writes ``results/cases/summary.json`` and ``summary.md`` (key number, status, wall time, DOFs,
Newton iterations), and with ``--records FILE`` the regression records that
``tests/test_cases.py`` holds every case to (``tests/case_records.toml``).  A case that does not
complete is recorded with its status, the head of its message and the key number of its
converged steps (the A10 cuff cases, the EcoFlex block runs and the sphere past its pressure
maximum today).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from scenes import EIGENVALUE_COLUMN, load_scene

from .runner import crossing, curve, run_many

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


def shipped_cases() -> list[str]:
    """Every runnable case, as its path under cases/ without .toml (bases excluded)."""
    return sorted(str(p.relative_to(CASES).with_suffix("")) for p in CASES.rglob("*.toml")
                  if not p.name.startswith("base_"))


def cheapest_fidelity(case: str) -> str:
    """The fidelity with the largest elements (mesh_size_mm / refine); of equal ones the scene's
    default (the cuff's fast and coarse share the 8 mm grid, fast with the looser Newton)."""
    scene = load_scene(CASES / f"{case}.toml")

    def size(k: str) -> float:
        return scene.fidelities[k].mesh_size_mm / scene.fidelities[k].refine

    return max(scene.fidelities, key=lambda k: (size(k), k == scene.default_fidelity))


def key_spec(case: str) -> tuple[str, str]:
    """(quantity, how): how is 'last', 'max', 'p180' (pressure where tip_angle_deg = 180) or
    'critical' (pressure where the tangent's lowest eigenvalue crosses zero)."""
    name = Path(case).name
    if name in ("column_euler", "ring_external"):
        return "pressure_kPa", "critical"
    if case.startswith("bending/"):
        return ("pressure_kPa", "p180") if name.endswith("_free") else ("block_force_N", "max")
    if case.startswith("cuff/"):
        if "volume" in name:
            return "pressure_mmHg", "last"
        if name.startswith("leg"):
            return "skin_mean_kPa", "last"
        return ("contact_force_N", "max") if name.startswith("contact") else ("inflation_mm", "max")
    return "inner_radius_mm", "last"


def key_number(case: str, steps: list[dict[str, Any]]) -> float | None:
    quantity, how = key_spec(case)
    if not steps:
        return None
    y = np.array([s[quantity] for s in steps], dtype=float)
    if how == "last":
        return float(y[-1])
    if how == "max":
        return float(y.max())
    if how == "critical":
        return crossing(y, -np.array([s[EIGENVALUE_COLUMN] for s in steps], dtype=float), 0.0)
    return crossing(*curve({"history": steps}, "tip_angle_deg"), 180.0)


def error_rel(steps: list[dict[str, Any]]) -> float | None:
    errs = [s["error_rel"] for s in steps if s.get("error_rel") is not None]
    return max(errs) if errs else None


def records_text(summary: list[dict[str, Any]], commit: str) -> str:
    lines = ["# Regression records of tests/test_cases.py: every shipped case run unchanged at its cheapest",
             "# fidelity (python -m studies.cases --records tests/case_records.toml), one key number each",
             "# (studies/cases.py says which), 1 rank per case.  A change that moves a key number by more than",
             "# rel_tol is a change of the results: rerun and review the diff.",
             f"# Runs made at commit {commit}.", ""]
    for r in summary:
        lines += [f'["{r["case"]}"]', f'fidelity = "{r["fidelity"]}"', f'status = "{r["status"]}"',
                  f'quantity = "{r["quantity"]}"', f'how = "{r["how"]}"']
        if r["status"] == "incomplete":  # a known failure is recorded as one: the test holds it to it
            lines.append(f"message = {json.dumps(r['message'].split(' from ')[0])}")
        if r["key"] is not None:  # of the converged steps, for an incomplete run too
            lines += [f"value = {r['key']!r}", "rel_tol = 1e-3"]
        lines += [f"newton_iterations = {r['newton_iterations']}", f"dofs = {r['dofs']}", f"wall_s = {r['wall_s']:.1f}"]
        if r.get("error_rel") is not None:
            lines.append(f"error_rel = {r['error_rel']!r}")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.cases", description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2, help="cases run at once, one MPI rank each")
    ap.add_argument("--out", type=Path, default=Path("results/cases"))
    ap.add_argument("--only", nargs="*", default=None, help="cases to run (paths under cases/ without .toml)")
    ap.add_argument("--records", type=Path, default=None, help="write the regression records here")
    args = ap.parse_args(argv)
    cases = args.only or shipped_cases()
    jobs = [(CASES / f"{c}.toml", args.out / c.replace("/", "__"), cheapest_fidelity(c)) for c in cases]
    print(f"{len(jobs)} cases at their cheapest fidelity, {args.workers} at a time")
    summary = []
    recs = run_many(jobs, workers=args.workers, fields=False)
    for case, (_, _, fid), rec in zip(cases, jobs, recs):
        quantity, how = key_spec(case)
        steps = rec.get("history", [])
        summary.append({"case": case, "fidelity": fid, "quantity": quantity, "how": how,
                        "key": key_number(case, steps) if rec.get("status") else None,
                        "status": rec.get("status", rec.get("error")), "message": rec.get("message", ""),
                        "wall_s": rec["wall_s"], "dofs": rec.get("dofs"),
                        "newton_iterations": rec.get("newton_iterations"), "error_rel": error_rel(steps)})
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    md = ["| case | fidelity | key number | status | wall (s) | DOFs | Newton its |", "| --- " * 7 + "|"]
    for r in summary:
        key = "-" if r["key"] is None else f"{r['quantity']} ({r['how']}) = {r['key']:.5g}"
        md.append(f"| {r['case']} | {r['fidelity']} | {key} | {r['status']} | {r['wall_s']:.0f} | {r['dofs']} | "
                  f"{r['newton_iterations']} |")
    (args.out / "summary.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    if args.records:  # the commits the runs were made at (a resumed run keeps its own)
        commits = {rec.get("git_commit", "?") for rec in recs}
        args.records.write_text(records_text(summary, ", ".join(sorted(commits))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
