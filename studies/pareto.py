"""``make pareto``: what each fidelity costs and how far it is from the converged answer.

For every scene family (``FAMILIES``, ``studies.pareto_families``: the families as data; the
quantities read off a run's history are ``studies.pareto_qois``, the extrapolation
``studies.richardson``):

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
does not count); its wall time is the one its process took when it ran, start-up included
(``studies.runner.PROCESS_FILE``), as a fresh point's is.  Files: ``results/pareto/<family>.json``,
``<family>.png`` (error against wall time, log-log, the measured front, fast / accurate /
baseline marked) and ``summary.md``, which also checks each family's targets
(``pareto_families.Target``: error, wall time, the ratio to ``baseline``, the median Newton
iterations per step) as met, missed or not measured.

Each family models only what its quantities need: the free-bending ramp stops at 185 deg, the
block-force ramp at 100 kPa (its references at the first step past 76.5 kPa: their quantities
are read at 25 and 75 kPa), the cuff chamber's at 120 mmHg (the hold and the release of the
cycle retrace it: the material is elastic and the run quasi-static).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
from collections.abc import Callable
from fnmatch import fnmatch
from pathlib import Path
from typing import Any

from .pareto_families import FAMILIES, Family, OrderStudy
from .pareto_qois import crossing, quadratic_at
from .pareto_records import recorded_rows
from .richardson import LEVELS, extrapolate, observed_order, richardson, unextrapolated
from .runner import read_sidecar, run_many

# the study's parts, importable from here as before
__all__ = ["FAMILIES", "LEVELS", "Family", "OrderStudy", "analyse", "check_targets", "crossing", "extrapolate", "front",
           "jobs", "main", "observed_order", "quadratic_at", "richardson", "unextrapolated"]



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
        add(family, f"reference_r{r}", overlay(fam.case, fam.overlay + fam.reference_overlay,
                                               f"{family}_reference_r{r}", {**fam.grid, "refine": r},
                                               fam.reference_solver), "point")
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


def extra_level_jobs(family: str, fam: Family, out: Path) -> list[tuple[int, Path, Path, str]]:
    """(level, scene file, run folder, fidelity) of each of the family's ``extra_levels``."""
    extra = dataclasses.replace(fam, levels=fam.extra_levels, ladder=(), order_study=None, cross_checks=())
    return [(lv, scene, folder, fid) for lv, (_, scene, folder, fid) in zip(fam.extra_levels, jobs(family, extra, out))]


def finished_levels(family: str, fam: Family, out: Path) -> tuple[int, ...]:
    """The family's levels and those of its ``extra_levels`` whose run folder holds a finished run
    of the very scene (``studies.runner.load_record``)."""
    from .runner import load_record

    done = [lv for lv, scene, folder, fid in extra_level_jobs(family, fam, out)
            if (rec := load_record(scene, folder, fid)) and rec.get("status") in ("completed", "stopped")]
    return tuple(sorted({*fam.levels, *done}))


def levels_under_way(family: str, fam: Family, out: Path) -> list[dict[str, Any]]:
    """The extra levels not finished whose run left a checkpoint (cut off, or still running):
    how far each has got (``fem.progress``: steps, load, quantities, and the labelled estimate of
    the rest)."""
    from fem.checkpoint import checkpoint_folder
    from fem.progress import read_progress

    under_way = []
    for lv, _, folder, _ in extra_level_jobs(family, fam, out):
        if lv not in fam.levels and (checkpoint_folder(folder) / "state.npz").is_file():
            prog = read_progress(folder)
            under_way.append({"level": lv, "summary": prog.summary(), **dataclasses.asdict(prog)})
    return under_way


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
    # The wall time compared is the process's without the C build of kernels the JIT cache did not
    # hold: the first run of a form pays it (20-45 s here), whichever point of the ladder that is,
    # and it would bias the ratio to the baseline, which runs first (fem.jit.compiled).
    jit_s = float((side or {}).get("wall_s", {}).get("jit_compile_s", 0.0))
    row: dict[str, Any] = {
        "label": label, "status": rec.get("status", rec.get("error")), "wall_s": round(rec["wall_s"] - jit_s, 2),
        "process_wall_s": round(rec["wall_s"], 2), "jit_compile_s": round(jit_s, 2),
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
                         for k in ("axial_size_factor", "root_zone_mm", "tip_zone_mm", "zone_size_factor",
                                   "refine_parts")},
                   peak_memory_MiB=round(side.get("memory", {}).get("peak_rss_MiB_sum", 0.0), 1),
                   failed_steps=side.get("failed_steps"))
    return row


def front(points: list[dict[str, Any]], tie: float = 1e-6) -> list[str]:
    """Labels of the points no other point beats in both wall time and error.

    Errors within ``tie`` (relative) of each other count as equal: two points that converge to
    the same discrete state differ only by their Newton tolerances (e.g. 2.4091246849e-2 against
    2.4091246856e-2), and the slower of them is not on the front."""
    ok = [p for p in points if isinstance(p.get("error_rel"), float)]

    def better(q: dict[str, Any], p: dict[str, Any]) -> bool:
        return q["error_rel"] < p["error_rel"] * (1.0 - tie)

    def as_good(q: dict[str, Any], p: dict[str, Any]) -> bool:
        return q["error_rel"] <= p["error_rel"] * (1.0 + tie)

    return [p["label"] for p in sorted(ok, key=lambda p: p["wall_s"])
            if not any(q["wall_s"] <= p["wall_s"] and better(q, p) or q["wall_s"] < p["wall_s"] and as_good(q, p)
                       for q in ok)]


def _reference(fam: Family, rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """The family's reference for quantity ``key``: Richardson on its levels, with the order
    observed on them (three levels) or borrowed from the order study (two levels)."""
    refs = [next((r for r in rows if r["label"] == f"reference_r{lv}"), None) for lv in fam.levels]
    values = [r.get(key) if r else None for r in refs]
    if not all(isinstance(v, float) for v in values):
        return {"values": values, "note": "a reference level did not reach the quantity"}
    out: dict[str, Any] = {"levels": list(fam.levels), "values": values, "dofs": [r["dofs"] for r in refs]}
    if len(values) < 2:
        return {**out, "note": "one level: nothing to extrapolate"}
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


def check_targets(fam: Family, points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each bound of the family's targets against its point's row (``analyse``'s, with error_rel
    and wall_vs_baseline): what, measured, goal, met (None where the point or the quantity is
    missing, e.g. no reference to have an error against)."""
    out = []
    for tg in fam.targets:
        row = next((p for p in points if p["label"] == tg.point), {})
        for what, key, goal in (("error", "error_rel", tg.max_error_rel), ("wall s", "wall_s", tg.max_wall_s),
                                ("x baseline", "wall_vs_baseline", tg.max_vs_baseline),
                                ("median Newton per step", "median_newton_per_step", tg.max_median_newton)):
            if goal is None:
                continue
            v = row.get(key)
            measured = float(v) if isinstance(v, (int, float)) else None
            out.append({"point": tg.point, "what": what, "measured": measured, "goal": goal,
                        "met": None if measured is None else measured <= goal})
    return out


def by_parts_reference(plain: dict[str, Any], parts: dict[str, Any] | None) -> dict[str, Any]:
    """The reference of one quantity: its levels' (``plain``), or, where three levels show no
    order and ``studies.term_orders`` took the error apart by parts of the grid (``parts``, that
    quantity's analysis), the parts' limit and error estimate, the levels' own kept as ``plain``."""
    if plain.get("observed_order") is not None or len(plain.get("values", [])) < 3 or not parts \
            or "extrapolated" not in parts:
        return plain
    orders = {k: t["observed_order"] for k, t in parts["parts"].items()}
    return {**{k: plain[k] for k in ("levels", "values", "dofs") if k in plain}, "observed_order": None,
            "extrapolated": parts["extrapolated"], "error_estimate": parts["error_estimate"],
            "error_estimate_rel": parts["error_estimate_rel"], "finest_error_rel": abs(parts["finest_error_rel"]),
            "from_parts": True, "part_orders": orders, "mixed_rel_at_3": parts["mixed"]["3"]["mixed_rel"],
            "note": "no order on the levels: the parts of the grid refined alone (studies/term_orders.py)",
            "plain": plain}


def analyse(family: str, fam: Family, rows: list[dict[str, Any]], by_parts: dict[str, Any] | None = None
            ) -> dict[str, Any]:
    """The family's references, errors, front and targets from its run rows; ``by_parts``: its
    error by parts of the grid (``<family>_parts.json``), the reference of a quantity whose
    levels show no order."""
    parts = (by_parts or {}).get("quantities", {})
    result: dict[str, Any] = {"family": family, "case": fam.case, "key": fam.key, "levels": list(fam.levels)}
    result["reference"] = by_parts_reference(_reference(fam, rows, fam.key), parts.get(fam.key))
    result["other_quantities"] = {q: by_parts_reference(_reference(fam, rows, q), parts.get(q))
                                  for q in fam.qois([]) if q != fam.key}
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
    result["targets"] = check_targets(fam, ladder)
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
    if ax.get_legend_handles_labels()[0]:  # no error to plot without a reference (--skip-reference)
        ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt_order(p: float | None) -> str:
    return "none (differences not monotone)" if p is None else f"{p:.2f}"


def _fmt_target(v: float, pct: bool) -> str:
    return f"{100 * v:.2f} %" if pct else f"{v:.3g}"


def summary_md(results: list[dict[str, Any]]) -> str:
    lines = ["# The speed-accuracy trade (make pareto)", ""]
    for res in results:
        ref = res.get("reference", {})
        lines += [f"## {res['family']} ({res['case']}): {res['key']}", ""]
        if "extrapolated" in ref:
            order = f"{ref['observed_order']:.2f}" if ref.get("observed_order") else "none"
            levels = ", ".join(str(r) for r in ref["levels"])
            how = (f"GCI, safety factor {ref['safety_factor']:g}" if "safety_factor" in ref
                   else "by parts of the grid: their GCIs and the mixed terms at refine 3" if ref.get("from_parts")
                   else f"the change between the last two levels, a lower bound: {ref.get('note', 'no order')}")
            source = f" (order from {ref['order_from']})" if ref.get("order_from") else ""
            lines += [f"Reference (refine {levels}: {', '.join(f'{v:.5g}' for v in ref['values'])} at "
                      f"{', '.join(f'{d:,}' for d in ref['dofs'])} DOFs): observed order {order}{source}, "
                      f"extrapolated {ref['extrapolated']:.5g}, error estimate ({how}) "
                      f"{100 * ref['error_estimate_rel']:.2f} %.", ""]
        parts = (res.get("by_parts") or {}).get("quantities", {}).get(res["key"], {})
        if "extrapolated" in parts:
            orders = ", ".join(f"{k} {_fmt_order(t['observed_order'])}" for k, t in parts["parts"].items())
            lines += [f"By parts of the grid ({res['family']}_parts.md, `python -m studies.term_orders`; the "
                      "reference where the levels show no order): extrapolated "
                      f"{parts['extrapolated']:.5g}, error estimate {100 * parts['error_estimate_rel']:.2f} % (the "
                      f"parts' orders: {orders}; the mixed terms at refine 3 "
                      f"{100 * parts['mixed']['3']['mixed_rel']:+.3f} %).", ""]
        if res.get("recorded_levels"):
            lines += [f"Recorded levels (studies/pareto_records.toml): {res['recorded_levels']['why']}"
                      + ("" if res["recorded_levels"]["used"] else "; not used") + ".", ""]
        for uw in res.get("levels_under_way", []):
            lines += [f"Refine {uw['level']} under way (its checkpoint; `python -m fem progress`):", "", "```",
                      uw["summary"], "```", ""]
        for cc in res.get("cross_checks", []):
            if "extrapolated" in cc:
                lines += [f"Cross-check {cc['name']} ({cc['fidelity']}; refine 1, 2, 3: "
                          f"{', '.join(f'{v:.5g}' for v in cc['values'])} at "
                          f"{', '.join(f'{d:,}' for d in cc['dofs'])} DOFs): observed order "
                          f"{_fmt_order(cc['observed_order'])}, extrapolated {cc['extrapolated']:.5g}, error estimate "
                          f"{100 * cc['error_estimate_rel']:.2f} %.", ""]
        if res.get("targets"):
            lines += ["Targets (issue 13; the wall times are those each point's run recorded):", "",
                      "| point | target | measured | goal | met |", "|---|---|---|---|---|"]
            for tg in res["targets"]:
                pct = tg["what"] == "error"
                got = "-" if tg["measured"] is None else _fmt_target(tg["measured"], pct)
                met = {True: "met", False: "missed", None: "not measured"}[tg["met"]]
                lines.append(f"| {tg['point']} | {tg['what']} | {got} | <= {_fmt_target(tg['goal'], pct)} | {met} |")
            lines.append("")
        lines += ["| point | front | DOFs | wall s | x baseline | Newton its | median/step | error % |",
                  "|---|---|---|---|---|---|---|---|"]
        for p in res["points"]:
            err = f"{100 * p['error_rel']:.3f}" if isinstance(p.get("error_rel"), float) else "-"
            lines.append(f"| {p['label']} | {'*' if p['label'] in res['front'] else ''} | {p.get('dofs') or '-'} | "
                         f"{p['wall_s']} | {p.get('wall_vs_baseline', '-')} | {p.get('newton_iterations', '-')} | "
                         f"{p.get('median_newton_per_step', '-')} | {err} |")
        lines.append("")
    return "\n".join(lines)


def write_summary(out: Path) -> None:
    """summary.md of every family analysed into ``out``, not only this invocation's (--only), each
    with its error by parts where ``studies.term_orders`` wrote one (``<family>_parts.json``)."""
    results = []
    for f in FAMILIES:
        if (out / f"{f}.json").exists():
            res = json.loads((out / f"{f}.json").read_text())
            if (out / f"{f}_parts.json").exists():
                res["by_parts"] = json.loads((out / f"{f}_parts.json").read_text())
            results.append(res)
    (out / "summary.md").write_text(summary_md(results))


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
        # each row with the sidecar of the run it reports (a ramp that ended short beside a complete
        # result of an earlier scene is in <folder>.incomplete: studies.runner.written_folder)
        rows = [record(label, rec, fam, read_sidecar(Path(rec.get("folder", folder))))
                for (label, _, folder, _), rec in zip(made, recs)]
        failed += [f"{family}/{r['label']}: {r['status']}" for r in rows if r["status"] not in ("completed", "stopped")]
        # an hours-long level with no finished run here: its recorded run, if this invocation's
        # levels reproduce the record's (studies.pareto_records)
        recorded, rec_note = recorded_rows(family, fam.key, rows)
        # a level read from the record may still be under way here (its run cut off): reported
        under_way = levels_under_way(family, fam, args.out)
        if recorded:
            rows += recorded
            fam = dataclasses.replace(fam, levels=tuple(sorted({*fam.levels, *rec_note["levels"]})))
        parts_json = args.out / f"{family}_parts.json"  # an earlier studies.term_orders of the family
        res = analyse(family, fam, rows, json.loads(parts_json.read_text()) if parts_json.is_file() else None)
        res["recorded_levels"] = rec_note
        res["levels_under_way"] = under_way
        (args.out / f"{family}.json").write_text(json.dumps(res, indent=1))
        figure(res, args.out / f"{family}.png")
        print(f"wrote {args.out / (family + '.json')}, {family}.png", flush=True)
    write_summary(args.out)
    for f in failed:
        print(f"error: {f}", file=sys.stderr)
    print(f"wrote {args.out / 'summary.md'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
