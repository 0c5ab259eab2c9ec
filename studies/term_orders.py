"""A reference's error by parts of the grid: each part refined alone, at its own nested levels.

Where a family's three nested levels show no order (the block force: -0.10 % from refine 1 to 2,
-0.37 % from 2 to 3), the error is taken apart.  The discretization error of a structured grid is
modelled as a sum of one term per part of the grid (``geometry.actuator.PARTS``: the axial
intervals, the graded zones, the thin layers through their thickness, the section's other
spans), each converging at its own rate, plus the terms that mix parts:

    f(h_1, ..., h_K) = f_inf + sum_k c_k h_k^p_k + (mixed terms).

Refine 1 with part k alone divided m = 2, 3 times (``refine_parts = {k = m}``, nested) gives
f_k(1) = f(1), f_k(2), f_k(3): its own observed order p_k and Richardson limit lim_k
(``studies.richardson``, at the GCI's safety factor 1.25).  Two terms of opposite sign can then
each converge while their sum does not shrink geometrically.

The family's refine 2 and 3 (every part divided 2, 3 times) measure the mixed terms, the part of
f_r - f(1) the parts' own changes do not add up to:

    I_r = f_r - f(1) - sum_k (f_k(r) - f(1)).

The limit is refine 3 corrected by each part's error left at m = 3,
f_inf = f_r3 + sum_k (lim_k - f_k(3)), which equals the additive limit from refine 1,
f(1) + sum_k (lim_k - f(1)), plus I_3.  Its error estimate is the parts' GCIs at m = 3, summed,
plus |I_3|: the mixed terms are not extrapolated, and those of the path from refine 1 to 3 bound
the ones left beyond it only if they shrink too, which two levels of them cannot show.

``python -m studies.term_orders --family bending_block`` runs the part levels (2 ranks, one at a
time, each reused once finished, as ``make pareto``'s points are) and reads refine 1, 2, 3 from
``results/pareto/<family>.json`` (``make pareto`` writes it; a recorded level counts as there).
Files: ``results/pareto/<family>_parts.json`` and ``<family>_parts.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from geometry.actuator import PARTS

from . import pareto
from .pareto import jobs, overlay, record, write_summary
from .pareto_families import FAMILIES, Family
from .richardson import LEVELS, richardson
from .runner import read_sidecar, run_many

# the families whose grid is the actuator's (geometry/actuator.py), and so has these parts
PART_FAMILIES = ("bending_block", "bending_free")
# Free bending by parts has not been measured: with the thin layers divided twice alone its path
# stopped at 68.7 kPa (docs/fidelity.md, "By parts, on free bending").


def part_jobs(family: str, fam: Family, out: Path, parts: tuple[str, ...] = PARTS) -> list[tuple[str, Path, Path, str]]:
    """(label, scene, folder, fidelity) of refine 1 (the family's reference_r1, its folder shared)
    and of each part divided 2 and 3 times with the rest of refine 1 (``<part>_x<m>``)."""
    base = next(j for j in jobs(family, fam, out) if j[0] == "reference_r1")
    made = [base]
    for part in parts:
        for m in LEVELS[1:]:
            label = f"{part}_x{m}"
            grid = {**fam.grid, "refine": 1, "mesh": {**fam.grid.get("mesh", {}), "refine_parts": {part: m}}}
            text = overlay(fam.case, fam.overlay + fam.reference_overlay, f"{family}_parts_{label}", grid,
                           fam.reference_solver)
            path = out / "scenes" / f"{family}_parts" / f"{label}.toml"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            made.append((label, path, out / "runs" / f"{family}_parts" / label, "point"))
    return made


def by_parts(f1: float, parts: dict[str, tuple[float, float]], levels: dict[int, float] | None = None
             ) -> dict[str, Any]:
    """The analysis of the module's docstring for one quantity.  ``f1``: refine 1; ``parts``:
    part -> (f_k(2), f_k(3)); ``levels``: the family's refine 2 and 3 where known ({2: f_r2, 3: f_r3})."""
    out: dict[str, Any] = {"refine_1": f1, "parts": {}}
    for part, (f2, f3) in parts.items():
        rich = richardson((f1, f2, f3))
        lim = rich["extrapolated"]
        out["parts"][part] = {"values": [f1, f2, f3], "change_rel": [f2 / f1 - 1.0, f3 / f1 - 1.0],
                              "observed_order": rich["observed_order"], "limit": lim,
                              "limit_change_rel": lim / f1 - 1.0, "left_at_3": lim - f3,
                              "gci": rich["error_estimate"], "note": rich.get("note", "")}
    terms = out["parts"].values()
    out["additive_limit"] = f1 + sum(t["limit"] - f1 for t in terms)
    gci = sum(t["gci"] for t in terms)
    levels = levels or {}
    out["mixed"] = {}
    for r, fr in sorted(levels.items()):
        summed = f1 + sum(t["values"][r - 1] - f1 for t in terms)
        out["mixed"][str(r)] = {"level": fr, "parts_summed": summed, "mixed": fr - summed,
                                "mixed_rel": (fr - summed) / abs(fr)}
    if 3 in levels:
        f_inf = levels[3] + sum(t["left_at_3"] for t in terms)
        est = gci + abs(out["mixed"]["3"]["mixed"])
        out.update(extrapolated=f_inf, error_estimate=est, error_estimate_rel=est / abs(f_inf),
                   finest_error_rel=levels[3] / f_inf - 1.0, parts_gci_rel=gci / abs(f_inf))
    else:
        out["note"] = "no refine 3: the additive limit from refine 1 only, its mixed terms not measured"
    return out


def analyse(family: str, fam: Family, rows: dict[str, dict[str, Any]], levels: dict[str, dict[int, float]],
            parts: tuple[str, ...]) -> dict[str, Any]:
    """Every quantity of the family, by parts; ``rows`` by label, ``levels`` quantity -> {2: .., 3: ..}."""
    keys = list(fam.qois([]))
    base = rows["reference_r1"]
    res: dict[str, Any] = {"family": family, "case": fam.case, "key": fam.key, "parts": list(parts),
                           "runs": list(rows.values()), "quantities": {}}
    for key in keys:
        vals = {p: (rows[f"{p}_x2"].get(key), rows[f"{p}_x3"].get(key)) for p in parts}
        if not isinstance(base.get(key), float) or not all(isinstance(v, float) for pair in vals.values()
                                                             for v in pair):
            res["quantities"][key] = {"note": "a level did not reach the quantity"}
            continue
        res["quantities"][key] = by_parts(base[key], vals, levels.get(key))  # type: ignore[arg-type]
    return res


def family_levels(path: Path, fam: Family) -> dict[str, dict[int, float]]:
    """Refine 2 and 3 of every quantity, from ``make pareto``'s JSON of the family (its rows, the
    recorded levels among them)."""
    if not path.is_file():
        return {}
    pts = {p["label"]: p for p in json.loads(path.read_text()).get("points", [])}
    out: dict[str, dict[int, float]] = {}
    for key in fam.qois([]):
        out[key] = {r: pts[f"reference_r{r}"][key] for r in (2, 3)
                    if isinstance(pts.get(f"reference_r{r}", {}).get(key), float)}
    return out


def reanalyse(out: Path, family: str, fam: Family, parts: dict[str, Any]) -> None:
    """The family's ``make pareto`` result analysed again with its error by parts (a quantity
    whose levels show no order takes the parts' limit as its reference: the ladder's errors,
    front and targets follow), from the rows it holds; its figure drawn again."""
    path = out / f"{family}.json"
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    rows = old["points"] + old.get("order_study_points", []) + [p for cc in old.get("cross_checks", [])
                                                                 for p in cc.get("points", [])]
    new = pareto.analyse(family, dataclasses.replace(fam, levels=tuple(old["levels"])), rows, parts)
    new.update({k: old[k] for k in ("recorded_levels", "levels_under_way") if k in old})
    path.write_text(json.dumps(new, indent=1))
    pareto.figure(new, out / f"{family}.png")


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:+.3f} %"


def summary_md(res: dict[str, Any]) -> str:
    lines = [f"# {res['family']} by parts of the grid (python -m studies.term_orders)", "",
             f"Case {res['case']}.  Each part divided 2 and 3 times alone from refine 1 "
             "(studies/term_orders.py has the model).", "",
             "| run | DOFs | wall s | Newton its | " + " | ".join(res["quantities"]) + " |",
             "|---|---|---|---|" + "---|" * len(res["quantities"])]
    for r in res["runs"]:
        vals = " | ".join(f"{r.get(k):.6g}" if isinstance(r.get(k), float) else "-" for k in res["quantities"])
        lines.append(f"| {r['label']} | {r.get('dofs')} | {r.get('wall_s')} | {r.get('newton_iterations')} | {vals} |")
    for key, q in res["quantities"].items():
        lines += ["", f"## {key}", ""]
        if "parts" not in q:
            lines.append(q["note"])
            continue
        lines += ["| part | x2 | x3 | observed order | limit of the part | left at x3 (GCI) |",
                  "|---|---|---|---|---|---|"]
        for part, t in q["parts"].items():
            p = "none" if t["observed_order"] is None else f"{t['observed_order']:.2f}"
            lines.append(f"| {part} | {_pct(t['change_rel'][0])} | {_pct(t['change_rel'][1])} | {p} | "
                         f"{_pct(t['limit_change_rel'])} | {t['left_at_3']:.4g} ({t['gci']:.2g}) |")
        lines.append("")
        for r, m in q["mixed"].items():
            lines.append(f"- refine {r}: {m['level']:.6g}; refine 1 plus the parts' changes {m['parts_summed']:.6g}; "
                         f"mixed terms {_pct(m['mixed_rel'])}.")
        lines.append(f"- additive limit from refine 1: {q['additive_limit']:.6g}.")
        if "extrapolated" in q:
            lines.append(f"- **limit: refine 3 corrected by the parts' errors left, {q['extrapolated']:.6g}, error "
                         f"estimate {100 * q['error_estimate_rel']:.2f} % (the parts' GCIs "
                         f"{100 * q['parts_gci_rel']:.2f} % plus the mixed terms at refine 3); refine 3 is "
                         f"{_pct(q['finest_error_rel'])} from it.**")
        else:
            lines.append(f"- {q['note']}.")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.term_orders", description=__doc__.splitlines()[0])
    ap.add_argument("--family", choices=PART_FAMILIES, default="bending_block")
    ap.add_argument("--out", type=Path, default=Path("results/pareto"))
    ap.add_argument("--np", type=int, default=2, help="ranks of every run")
    ap.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    args = ap.parse_args(argv)
    fam = FAMILIES[args.family]
    parts = tuple(args.parts)
    made = part_jobs(args.family, fam, args.out, parts)
    print(f"{args.family}: {len(made)} runs (refine 1 and each part x2, x3)", flush=True)
    recs = run_many([(scene, folder, fid) for _, scene, folder, fid in made], workers=1, ranks=args.np, fields=False)
    rows = {label: record(label, rec, fam, read_sidecar(Path(rec.get("folder", folder))))
            for (label, _, folder, _), rec in zip(made, recs)}
    bad = [f"{lb}: {r['status']}" for lb, r in rows.items() if r["status"] not in ("completed", "stopped")]
    for b in bad:
        print(f"error: {args.family} by parts, {b}", file=sys.stderr)
    if bad:
        return 1
    res = analyse(args.family, fam, rows, family_levels(args.out / f"{args.family}.json", fam), parts)
    (args.out / f"{args.family}_parts.json").write_text(json.dumps(res, indent=1))
    (args.out / f"{args.family}_parts.md").write_text(summary_md(res))
    reanalyse(args.out, args.family, fam, res)
    write_summary(args.out)
    print(f"wrote {args.out / (args.family + '_parts.json')}, {args.family}_parts.md, summary.md", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
