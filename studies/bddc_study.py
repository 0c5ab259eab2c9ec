"""``make scaling``'s BDDC rows: a domain-decomposition preconditioner on the tangents GAMG does
not converge on, against subdomain count and mesh size, measured.

GAMG stalls on the bending actuator and the cuff chamber (``studies/gamg_diagnosis.py``): the
near-incompressibility and the fiber families make low-energy modes that locally rigid
aggregates do not represent.  BDDC builds its coarse space from the subdomains instead (each
rank's Neumann matrix, ``fem.matis``; primal corners, edges and faces with the rigid-body modes,
``fem.petsc_options.bddc_options``).  Each row is one tangent solve (``fem.linear_probe --solver bddc``,
u = 0, t = 0.05), one subdomain per rank, FGMRES to 1e-8 of the true residual, limit 300;
ranks above the 2 cores are oversubscribed (counts, not times, are the point there).  Each row
runs once: the mesh partition, and with it the subdomains, is the same at every run
(``geometry.gmsh_io.create_mesh``; before, PT-Scotch's threads gave a new one each time, and the
actuator at 4 mm was repeated for the spread).  Every converged row's energy du . R is compared
with MUMPS's on the same tangent.
Then the memory series: both solvers on the actuator at 1.4 and 1 mm on 2, 4 and 8 ranks, and
the fit MiB = c N^a p^b of each (the memory ``linear = "auto"`` projects,
``fem.petsc_options.MEMORY_FITS``).  Memory, unlike time, is measured on oversubscribed ranks too.
Files: ``results/scaling/bddc.json``, ``bddc_memory.json`` and ``bddc.md``.  ``--quick``: the tube
at 1.6 mm on 2 ranks, and its memory series at 2.4 / 1.6 mm on 2 / 4 ranks (the pipeline's test).
``--large`` (not in ``make scaling``; about 20 min and 19 GiB at its largest row): the thin-layer
size series beyond 2e5 DOFs on 2 ranks, as large as this machine's memory holds, both solvers
per row, and where the two time fits cross (``crossover``).  Files ``bddc_large.json``, ``bddc_large.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from studies.scaling import fit_power, probe
from studies.sweep import write_if_changed

TUBE = ("tube", "cases/tube_neohooke.toml")
ACTUATOR = ("bending", "cases/bending/8-10-16_dragon_skin_10_free.toml")
CUFF = ("cuff_chamber", "cases/cuff/base_cycle.toml")
# (family, scene, mesh size mm, ranks, repeats): 2 / 4 / 8 subdomains, a finer mesh on 2 / 4, and the
# size series on 2 (to 2e5 DOFs: where BDDC would overtake MUMPS on this machine, if it did).
ROWS: list[tuple[str, str, float, int, int]] = (
    [(*TUBE, 1.6, n, 1) for n in (2, 4, 8)]
    + [(*ACTUATOR, 4.0, n, 1) for n in (2, 4, 8)] + [(*ACTUATOR, 2.0, n, 1) for n in (2, 4)]
    + [(*ACTUATOR, h, 2, 1) for h in (1.4, 1.0)]
    + [(*CUFF, 8.0, n, 1) for n in (2, 4, 8)] + [(*CUFF, 4.0, n, 1) for n in (2, 4)]
    + [(*CUFF, h, 2, 1) for h in (2.0, 1.2)])
QUICK = [(*TUBE, 1.6, 2, 1)]
# beyond 2e5 DOFs, 2 ranks: the actuator to 3.7e5 (0.7 mm), the cuff chamber to 8.7e5 (0.6 mm; both solvers
# peak at about 19 GiB there, 0.55 mm's 1.03e6 DOFs would not fit the 24 GiB)
LARGE = ([(*ACTUATOR, h, 2, 1) for h in (1.4, 1.0, 0.7)]
         + [(*CUFF, h, 2, 1) for h in (1.2, 0.8, 0.6)])
# (scene, mesh sizes, ranks) of the memory series; the quick one has as many points as the fit has parameters
MEMORY = (ACTUATOR[1], (1.4, 1.0), (2, 4, 8))
QUICK_MEMORY = (TUBE[1], (2.4, 1.6), (2, 4))
KEYS = ("dofs", "ranks", "krylov_iterations", "converged", "residual_rel", "energy_Nmm", "setup_s", "solve_s",
        "linear_s", "solver_KiB_per_dof", "solver_MiB_sum", "rss_peak_MiB_max_rank", "matis_vs_aij_rel",
        "bddc_estimate_MiB_sum")


def run(rows: list[tuple[str, str, float, int, int]], out: Path, mumps: dict) -> list[dict]:
    """``mumps``: the MUMPS records on 2 ranks by (scene, h), filled here and read again by the memory series."""
    recs = []
    for family, scene, h, ranks, repeats in rows:
        if (scene, h) not in mumps:
            mumps[(scene, h)] = probe(scene, h, "mumps", 2, out)
        m = mumps[(scene, h)]
        for rep in range(repeats):
            b = probe(scene, h, "bddc", ranks, out, tag=f"r{rep + 1}")
            rec = {"family": family, "scene_file": scene, "mesh_size_mm": h, "ranks": ranks, "repeat": rep + 1}
            if "error" in b:
                rec["error"] = b["error"]
            else:
                rec.update({k: b.get(k) for k in KEYS})
                rec["mumps_linear_s_np2"] = m.get("linear_s")
                rec["mumps_KiB_per_dof_np2"] = m.get("solver_KiB_per_dof")
                rec["mumps_MiB_np2"] = m.get("solver_MiB_sum")
                rec["mumps_estimate_MiB_np2"] = m.get("mumps_estimate_MiB_sum")
                if b["converged"] and "energy_Nmm" in m:
                    rec["energy_diff_vs_mumps_rel"] = abs(b["energy_Nmm"] / m["energy_Nmm"] - 1.0)
            print(json.dumps({k: rec.get(k) for k in ("family", "mesh_size_mm", "ranks", "dofs", "krylov_iterations",
                                                      "residual_rel", "error")}), flush=True)
            recs.append(rec)
    return recs


def fit_memory(recs: list[dict]) -> dict | None:
    """MiB = c N^a p^b by least squares in log space over records with ``dofs``, ``ranks`` and
    ``solver_MiB_sum``; None unless the points fix all three (two sizes and two rank counts at
    least).  ``residuals``: measured / fitted - 1 per point."""
    pts = [(r["dofs"], r["ranks"], r["solver_MiB_sum"]) for r in recs if r.get("solver_MiB_sum", 0) > 0]
    A = np.array([[1.0, math.log(n), math.log(p)] for n, p, _ in pts]).reshape(-1, 3)
    if len(pts) < 3 or np.linalg.matrix_rank(A) < 3:
        return None
    y = np.log([m for _, _, m in pts])
    (logc, a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = np.exp(y - A @ np.array([logc, a, b])) - 1.0
    return {"c": float(math.exp(logc)), "a": float(a), "b": float(b), "points": len(pts),
            "max_abs_residual": float(np.abs(res).max()), "residuals": [round(float(x), 4) for x in res]}


def memory_series(series: tuple[str, tuple[float, ...], tuple[int, ...]], recs: list[dict], mumps: dict,
                  out: Path) -> dict:
    """Both solvers' memory at each (size, ranks) of ``series``, reusing the rows already run
    (``recs``, ``mumps``), and each solver's fit."""
    scene, sizes, ranks = series
    have = {("bddc", r["mesh_size_mm"], r["ranks"]): r for r in recs if r["scene_file"] == scene and "error" not in r}
    have.update({("mumps", h, 2): m for (sc, h), m in mumps.items() if sc == scene and "error" not in m})
    points: dict[str, list[dict]] = {"mumps": [], "bddc": []}
    for h in sizes:
        for n in ranks:
            for solver in ("mumps", "bddc"):
                r = have.get((solver, h, n)) or probe(scene, h, solver, n, out, tag="mem")
                row = {"solver": solver, "mesh_size_mm": h, "ranks": n}
                row.update({k: r.get(k) for k in ("dofs", "solver_MiB_sum", "solver_KiB_per_dof",
                                                  "rss_peak_MiB_max_rank", "krylov_iterations", "error")})
                print(json.dumps(row), flush=True)
                points[solver].append(row)
    return {"scene_file": scene, "points": points,
            "fits": {s: fit_memory([r for r in pts if not r.get("error")]) for s, pts in points.items()}}


def memory_table(mem: dict) -> str:
    lines = ["", "## Memory against ranks (both solvers, resident growth of the solve summed over the ranks)", "",
             f"Scene {mem['scene_file']}.  Ranks above 2 share the 2 cores; memory, unlike time, does not "
             "depend on that.", "",
             "| h mm | DOFs | ranks | MUMPS MiB | BDDC MiB | BDDC / MUMPS | largest rank MiB, MUMPS / BDDC |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for m, b in zip(mem["points"]["mumps"], mem["points"]["bddc"]):
        if m.get("error") or b.get("error"):
            lines.append(f"| {m['mesh_size_mm']:g} | | {m['ranks']} | failed: {m.get('error') or b.get('error')} "
                         "| | | |")
            continue
        lines.append(f"| {m['mesh_size_mm']:g} | {m['dofs']:,} | {m['ranks']} | {m['solver_MiB_sum']:,.0f} "
                     f"| {b['solver_MiB_sum']:,.0f} | {b['solver_MiB_sum'] / m['solver_MiB_sum']:.2f} "
                     f"| {m['rss_peak_MiB_max_rank']:,.0f} / {b['rss_peak_MiB_max_rank']:,.0f} |")
    lines.append("")
    for s, f in mem["fits"].items():
        lines.append(f"- {s}: " + (f"MiB = {f['c']:.3g} N^{f['a']:.3f} p^{f['b']:.3f} (residuals within "
                                   f"{100 * f['max_abs_residual']:.0f} %)" if f else "no fit (too few points)"))
    return "\n".join(lines) + "\n"


def crossover(recs: list[dict]) -> dict:
    """Per family, power laws s = c N^p fitted to BDDC's and MUMPS's time on 2 ranks over the largest
    three sizes, and the N where they cross: N* = (c_bddc / c_mumps)^(1 / (p_mumps - p_bddc)).  None
    where MUMPS does not grow faster (no crossover ahead).  ``measured``: N* lies within the rows run."""
    out = {}
    for fam in dict.fromkeys(r["family"] for r in recs):
        rows = [r for r in recs if r["family"] == fam and r["ranks"] == 2 and "error" not in r and r["converged"]]
        n = [float(r["dofs"]) for r in rows]
        fb = fit_power(n, [r["linear_s"] for r in rows])
        fm = fit_power(n, [r["mumps_linear_s_np2"] for r in rows])
        if fb is None or fm is None:
            out[fam] = None
            continue
        star = (fb["c"] / fm["c"]) ** (1.0 / (fm["p"] - fb["p"])) if fm["p"] > fb["p"] else None
        out[fam] = {"bddc": fb, "mumps": fm, "crossover_dofs": star,
                    "measured": star is not None and min(n) <= star <= max(n)}
    return out


def crossover_lines(cross: dict) -> list[str]:
    lines = ["", "## Where BDDC overtakes MUMPS on 2 ranks (time fits over the largest three sizes)", ""]
    for fam, c in cross.items():
        if c is None:
            lines.append(f"- {fam}: too few converged rows to fit")
            continue
        b, m = c["bddc"], c["mumps"]
        where = ("no crossover ahead (MUMPS does not grow faster)" if c["crossover_dofs"] is None else
                 f"crossover at {c['crossover_dofs']:.3g} DOFs ("
                 + ("within the rows run" if c["measured"] else "extrapolated beyond the rows run") + ")")
        lines.append(f"- {fam}: BDDC s = {b['c']:.3g} N^{b['p']:.2f}, MUMPS s = {m['c']:.3g} N^{m['p']:.2f}; {where}")
    return lines


def estimate_lines(recs: list[dict]) -> list[str]:
    """What ``linear = "auto"`` reads against what the solves took, per row on 2 ranks: MUMPS's analyses
    (``fem.mumps_memory``: of the tangent, and of BDDC's subdomain factorizations) and the actuator's
    fits (``fem.petsc_options.MEMORY_FITS``)."""
    from fem.petsc_options import solver_memory_MiB

    lines = ["", "## The memory auto reads, against the memory measured (2 ranks, MiB summed over the ranks)", "",
             "| family | DOFs | MUMPS measured | MUMPS analysis | analysis / measured | MUMPS fit / measured "
             "| BDDC measured | BDDC analysis | analysis / measured | BDDC fit / measured |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in recs:
        m, e = r.get("mumps_MiB_np2"), r.get("mumps_estimate_MiB_np2")
        if "error" in r or r["ranks"] != 2 or not m or not e:
            continue
        n, b, eb = r["dofs"], r["solver_MiB_sum"], r.get("bddc_estimate_MiB_sum")
        fit_m, fit_b = solver_memory_MiB("mumps", n, 2) / m, solver_memory_MiB("bddc", n, 2) / b
        est_b = f"{eb:,.0f} | {eb / b:.2f}" if eb else "- | -"
        lines.append(f"| {r['family']} | {n:,} | {m:,.0f} | {e:,.0f} | {e / m:.2f} | {fit_m:.2f} | {b:,.0f} "
                     f"| {est_b} | {fit_b:.2f} |")
    return lines


def _pair(r: dict) -> str:
    """The time ratio and the memory per DOF against MUMPS, for a row on 2 ranks (MUMPS's ranks)."""
    m_s, m_kib = r.get("mumps_linear_s_np2"), r.get("mumps_KiB_per_dof_np2")
    if r["ranks"] != 2 or not m_s or m_kib is None:
        return "- | -"
    return f"{r['linear_s'] / m_s:.2f} | {r['solver_KiB_per_dof']:.1f} / {m_kib:.1f}"


def table(recs: list[dict]) -> str:
    lines = ["# BDDC on the thin-layer tangents (results/scaling)", "",
             "One tangent solve per row (u = 0, t = 0.05), one subdomain per rank, FGMRES to 1e-8 of the true "
             "residual, limit 300.  Ranks above 2 share the 2 cores: their times are not speeds.  MUMPS: the same "
             "tangent on 2 ranks.", "",
             "| family | h mm | DOFs | ranks | run | BDDC its | residual | energy vs MUMPS | BDDC s "
             "| MUMPS s (2 ranks) | BDDC / MUMPS (2 ranks) | KiB/DOF BDDC / MUMPS (2 ranks) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in recs:
        if "error" in r:
            lines.append(f"| {r['family']} | {r['mesh_size_mm']:g} | | {r['ranks']} | {r['repeat']} | "
                         f"failed: {r['error']} | | | | | | |")
            continue
        its = f"{r['krylov_iterations']}" + ("" if r["converged"] else ", not converged")
        e = r.get("energy_diff_vs_mumps_rel")
        lines.append(f"| {r['family']} | {r['mesh_size_mm']:g} | {r['dofs']:,} | {r['ranks']} | {r['repeat']} "
                     f"| {its} | {r['residual_rel']:.1e} | " + (f"{e:.1e}" if e is not None else "-")
                     + f" | {r['linear_s']:.2f} | {r['mumps_linear_s_np2']} | " + _pair(r) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.bddc_study", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/scaling"))
    ap.add_argument("--quick", action="store_true", help="the tube at 1.6 mm on 2 ranks (the test)")
    ap.add_argument("--large", action="store_true", help="the thin-layer size series beyond 2e5 DOFs (about 20 min)")
    args = ap.parse_args(argv)
    mumps: dict[tuple[str, float], dict] = {}
    if args.large:
        return large(args.out, mumps)
    recs = run(QUICK if args.quick else ROWS, args.out, mumps)
    mem = memory_series(QUICK_MEMORY if args.quick else MEMORY, recs, mumps, args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    md = table(recs) + memory_table(mem) + "\n".join(estimate_lines(recs)) + "\n"
    for name, text in (("bddc.json", json.dumps(recs, indent=1)), ("bddc_memory.json", json.dumps(mem, indent=1)),
                       ("bddc.md", md)):
        write_if_changed(args.out / name, text)
    print(md)
    failed = [r for pts in mem["points"].values() for r in pts if r.get("error")]
    return 0 if all("error" not in r for r in recs) and not failed else 1


def large(out: Path, mumps: dict) -> int:
    recs = run(LARGE, out, mumps)
    cross = crossover(recs)
    out.mkdir(parents=True, exist_ok=True)
    md = table(recs).replace("# BDDC on the thin-layer tangents", "# BDDC and MUMPS beyond 2e5 DOFs", 1)
    md += "\n".join(crossover_lines(cross) + estimate_lines(recs)) + "\n"
    for name, text in (("bddc_large.json", json.dumps({"rows": recs, "crossover": cross}, indent=1)),
                       ("bddc_large.md", md)):
        write_if_changed(out / name, text)
    print(md)
    return 0 if all("error" not in r for r in recs) else 1


if __name__ == "__main__":
    sys.exit(main())
