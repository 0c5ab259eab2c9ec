"""``make scaling``: what the linear solvers cost against problem size and ranks, measured, and
what a converged cuff or a 1e7-DOF actuator would cost, projected from those measurements.

Every record is one ``python -m fem.linear_probe`` process: one tangent solve of a scene
family's scene at a mesh size, with MUMPS or with the iterative path (GAMG, ``[solver] linear =
"gamg"``), on 1 or 2 ranks.  Files in ``results/scaling/``:

- ``linear_series.json``: the refinement series of each family and solver (2 ranks): DOFs,
  Krylov iterations, set-up and solve time, memory, and the energy du . R, by which the GAMG
  answer is checked against MUMPS's at the same size;
- ``strong.json``: the same solve on 1 and 2 ranks (speed-up, parallel efficiency);
- ``projection.json``: power-law fits of the measured series (time and memory against DOFs),
  the crossover DOF count where one exists, and the projections, labelled as projections, with
  every assumption stated in the record;
- ``scaling.png`` and ``summary.md``.

A family's GAMG series stops at the first size where GAMG does not converge in its iteration
limit: a larger mesh would cost more and show the same.  ``--quick`` runs two small tube sizes
only (the test of this pipeline).  ``--showcase [tube|cuff]`` runs one large scene to its final
load instead (``studies.showcase``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from fem.launch import failure_line, run_fem
from fem.petsc_options import AUTO_MEMORY_FRACTION, MEMORY_FITS
from studies.showcase import CUFF_LARGE_MESH_MM, CUFF_SHOWCASE_MESH_MM, SHOWCASE_MESH_MM, SHOWCASES, showcase
from studies.sweep import write_if_changed

FAMILIES: dict[str, tuple[str, list[float]]] = {
    # kappa/mu = 100 everywhere; the tube is homogeneous, the others have thin stiff layers.
    # A name ending in _mixed is its scene in the mixed (u, p) formulation (GAMG = the Schur
    # fieldsplit with GAMG on the displacement block).
    "tube": ("cases/tube_neohooke.toml", [1.6, 0.8, 0.5, 0.35, 0.25]),
    "tube_mixed": ("cases/tube_neohooke.toml", [1.6, 0.8, 0.5, 0.35]),
    "bending": ("cases/bending/8-10-16_dragon_skin_10_free.toml", [4.0, 3.0, 2.0, 1.4]),
    "bending_mixed": ("cases/bending/8-10-16_dragon_skin_10_free.toml", [4.0, 2.0]),
    "cuff_chamber": ("cases/cuff/base_cycle.toml", [8.0, 4.0, 3.0, 2.0]),
}
QUICK: dict[str, tuple[str, list[float]]] = {"tube": ("cases/tube_neohooke.toml", [1.6, 1.2])}


# The solver studies measure the P2 tetrahedral tangent they were built on: a scene's fast_tet
# where it has one (the free bending scenes, whose fast is serendipity bricks), else its default.
TETRAHEDRA = "fast_tet"


def probe_fidelity(scene: str) -> str:
    """The fidelity of ``scene`` whose element the probes take (``TETRAHEDRA`` where defined)."""
    from scenes import load_scene

    s = load_scene(Path(scene).resolve())
    return TETRAHEDRA if TETRAHEDRA in s.fidelities else s.default_fidelity


def family_scene(family: str, scene: str, out: Path) -> str:
    """The scene a family probes: the case itself, or for a *_mixed family an overlay of it with
    its probe fidelity (probe_fidelity) in the mixed formulation."""
    if not family.endswith("_mixed"):
        return scene

    base = Path(scene).resolve()
    fid = probe_fidelity(scene)
    path = out / "scenes" / f"{family}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'[scene]\nextends = "{base}"\nname = "{family}"\n[fidelity.{fid}]\nformulation = "mixed"\n')
    return str(path)
# Model A's DOFs are counted (meshed, not solved) at these sizes, and extrapolated to 1 mm.
MODEL_A = ("cases/cuff/cuffA_sylgard184.toml", [8.0, 6.0])
NODE_MEMORY_GIB = 24.0  # a node like this machine (2 cores, 24 GiB)
NODE_RANKS = 2


def probe(scene: str, h: float, solver: str, ranks: int, out: Path, mesh_only: bool = False,
          petsc: dict[str, str] | None = None, tag: str = "") -> dict:
    """One probe process; its record, or a record with ``error`` if it failed.  ``petsc`` adds
    options to the solver's; ``tag`` names such a variant's record file."""
    name = f"{Path(scene).stem}-h{h:g}-{solver}-np{ranks}" + ("-mesh" if mesh_only else "") + (f"-{tag}" if tag else "")
    path = out / "probes" / f"{name}.json"
    args = [scene, "--mesh-size-mm", f"{h:g}", "--solver", solver, "--json", str(path),
            "--fidelity", probe_fidelity(scene)]
    extra = ["--petsc", *(f"{k}={v}" for k, v in petsc.items())] if petsc else []
    proc = run_fem(*args, *(["--mesh-only"] if mesh_only else []), *extra, ranks=ranks, module="fem.linear_probe")
    if proc.returncode != 0 or not path.exists():
        return {"scene_file": scene, "mesh_size_mm": h, "solver": solver, "ranks": ranks,
                "error": failure_line(proc.stderr)}
    rec = json.loads(path.read_text())
    rec.pop("versions", None)
    return rec


FIT_POINTS = 3  # the fits read the largest sizes: the asymptotic slope, which projections extrapolate


def fit_power(n: list[float], y: list[float], last: int = FIT_POINTS) -> dict | None:
    """y = c N^p by least squares in log-log over the ``last`` largest N; None with fewer than
    two points."""
    pts = sorted((a, b) for a, b in zip(n, y) if a > 0 and b > 0)[-last:]
    if len(pts) < 2:
        return None
    x, v = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    p, logc = np.polyfit(x, v, 1)
    return {"c": float(math.exp(logc)), "p": float(p), "points": len(pts), "range_dofs": [pts[0][0], pts[-1][0]]}


def at(fit: dict, n: float) -> float:
    return fit["c"] * n ** fit["p"]


def series(families: dict, out: Path, ranks: int) -> list[dict]:
    rows = []
    for family, (case, sizes) in families.items():
        scene = family_scene(family, case, out)
        gamg_ok = True
        for h in sizes:
            mumps = probe(scene, h, "mumps", ranks, out)
            mumps["family"] = family
            rows.append(mumps)
            print(json.dumps({k: mumps.get(k) for k in ("family", "solver", "dofs", "linear_s", "error")}), flush=True)
            if not gamg_ok:
                continue
            gamg = probe(scene, h, "gamg", ranks, out)
            gamg["family"] = family
            if "energy_Nmm" in gamg and "energy_Nmm" in mumps:
                gamg["energy_diff_vs_mumps_rel"] = abs(gamg["energy_Nmm"] / mumps["energy_Nmm"] - 1.0)
            rows.append(gamg)
            print(json.dumps({k: gamg.get(k) for k in ("family", "solver", "dofs", "krylov_iterations", "linear_s",
                                                       "converged", "error")}), flush=True)
            gamg_ok = bool(gamg.get("converged"))
    return rows


def strong(families: dict, out: Path) -> list[dict]:
    """Each family's second size (its first for a one-size family) on 1 and 2 ranks."""
    rows = []
    for family, (case, sizes) in families.items():
        if family.endswith("_mixed"):
            continue  # its strong scaling is that of the same solvers on the displacement form
        scene = family_scene(family, case, out)
        h = sizes[min(1, len(sizes) - 1)]
        for solver in ("mumps", "gamg"):
            recs = {r: probe(scene, h, solver, r, out) for r in (1, 2)}
            one, two = recs[1], recs[2]
            row = {"family": family, "solver": solver, "mesh_size_mm": h, "dofs": one.get("dofs"),
                   "linear_s": {r: recs[r].get("linear_s") for r in recs},
                   "assemble_s": {r: recs[r].get("assemble_s") for r in recs},
                   "krylov_iterations": {r: recs[r].get("krylov_iterations") for r in recs},
                   "converged": all(recs[r].get("converged") for r in recs)}
            if one.get("linear_s") and two.get("linear_s"):
                row["speedup_linear"] = round(one["linear_s"] / two["linear_s"], 3)
                row["efficiency_linear"] = round(row["speedup_linear"] / 2, 3)
                row["speedup_assemble"] = round(one["assemble_s"] / two["assemble_s"], 3)
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


LARGE_FILE = "bddc_large.json"  # make scaling-large's rows (studies/bddc_study.py --large)


def large_mumps_rows(out: Path) -> list[dict]:
    """The MUMPS solves of ``make scaling-large`` in ``out`` (2 ranks, the thin-layer families beyond
    2e5 DOFs, the same probe), as rows of the series; none if it has not been run."""
    path = out / LARGE_FILE
    if not path.exists():
        return []
    recs = json.loads(path.read_text())["rows"]
    return [{"family": r["family"], "solver": "mumps", "dofs": r["dofs"], "linear_s": r["mumps_linear_s_np2"],
             "solver_MiB_sum": r["mumps_MiB_np2"], "from": LARGE_FILE}
            for r in recs if r.get("ranks") == 2 and r.get("mumps_linear_s_np2") and r.get("mumps_MiB_np2")]


def projection(rows: list[dict], strong_rows: list[dict], model_a: list[dict], large: list[dict] = ()) -> dict:
    """Fits of the measured series, the crossover, and the two projections the issue asks for.
    ``large``: MUMPS rows beyond the series (``large_mumps_rows``); MUMPS's fits of a family then run
    over its largest three sizes of both, so that the projections extrapolate from 3.7e5 (actuator)
    and 8.7e5 DOFs (cuff chamber) instead of 8e4."""
    fits: dict[str, dict] = {}
    for family in sorted({r["family"] for r in rows}):
        mine = [r for r in rows if r["family"] == family and "dofs" in r and "linear_s" in r]
        mumps = [r for r in mine if r["solver"] == "mumps"] + [r for r in large if r["family"] == family]
        gamg = [r for r in mine if r["solver"] == "gamg" and r.get("converged")]
        f = {"mumps_time_s": fit_power([r["dofs"] for r in mumps], [r["linear_s"] for r in mumps]),
             "mumps_memory_MiB": fit_power([r["dofs"] for r in mumps], [r["solver_MiB_sum"] for r in mumps]),
             "mumps_points_from": sorted({r.get("from", "linear_series.json") for r in mumps}),
             "gamg_converged_sizes": len(gamg),
             "gamg_not_converged": [{"dofs": r["dofs"], "krylov_iterations": r["krylov_iterations"],
                                     "residual_rel": r["residual_rel"]}
                                    for r in mine if r["solver"] == "gamg" and not r.get("converged")]}
        if len(gamg) >= 2:
            f["gamg_time_s"] = fit_power([r["dofs"] for r in gamg], [r["linear_s"] for r in gamg])
            f["gamg_iterations"] = fit_power([r["dofs"] for r in gamg], [r["krylov_iterations"] for r in gamg])
            f["gamg_memory_MiB"] = fit_power([r["dofs"] for r in gamg], [max(r["solver_MiB_sum"], 1.0) for r in gamg])
            f["gamg_s_per_iteration_per_dof"] = float(np.median([r["solve_s"] / r["krylov_iterations"] / r["dofs"]
                                                                 for r in gamg]))
            f["crossover_dofs"] = crossover(f["mumps_time_s"], f["gamg_time_s"])
        else:
            f["crossover_dofs"] = None
            f["crossover_note"] = ("GAMG did not converge in its iteration limit on this family at the sizes run, "
                                   "so it does not beat MUMPS at any size measured")
        fits[family] = f

    speedup = [r["speedup_linear"] for r in strong_rows if r["solver"] == "mumps" and r.get("speedup_linear")]
    s2 = float(np.median(speedup)) if speedup else 1.0
    proj: dict = {"label": "PROJECTION, not a measurement: power laws fitted to the measured series, "
                           "extrapolated beyond the sizes run",
                  "fits": fits, "mumps_speedup_1_to_2_ranks": s2}

    cuff = fits.get("cuff_chamber", {})
    counted = [r for r in model_a if "dofs" in r]
    chamber = [r for r in rows if r.get("family") == "cuff_chamber" and r["solver"] == "mumps" and "dofs" in r]
    if cuff.get("mumps_time_s") and len(counted) >= 1 and len(chamber) >= 2:
        # DOFs against mesh size, from the chamber series (the same builder and layers)
        # DOFs = c (1/h)^p over the finest sizes
        size_fit = fit_power([1.0 / r["mesh_size_mm"] for r in chamber], [r["dofs"] for r in chamber])
        ref = counted[-1]
        n1 = ref["dofs"] * ref["mesh_size_mm"] ** size_fit["p"]
        proj["cuff_model_a_1mm"] = solve_cost(n1, cuff, s2, {
            "dofs_from": f"Model A meshed at {ref['mesh_size_mm']:g} mm ({ref['dofs']} DOFs), scaled by (1/h)^"
                         f"{size_fit['p']:.2f} (the chamber series' DOFs against mesh size, finest three)",
            "tangent_solves": 44 * 4, "tangent_solves_from": "the cycle's 44 load steps x 4 Newton iterations"})
    bend = fits.get("bending", {})
    if bend.get("mumps_time_s"):
        proj["actuator_1e7_dofs"] = solve_cost(1e7, bend, s2, {
            "tangent_solves": 40 * 4, "tangent_solves_from": "about 40 load steps to 180 deg x 4 Newton iterations"})
    tube = fits.get("tube", {})
    if tube.get("gamg_time_s") and bend.get("mumps_time_s"):
        n = 1e7
        its = at(tube["gamg_iterations"], n)
        proj["actuator_1e7_dofs_if_gamg_converged_as_on_the_tube"] = {
            "dofs": n, "krylov_iterations": round(its, 1),
            "linear_s_one_node": round(its * tube["gamg_s_per_iteration_per_dof"] * n / (s2 / 2 * NODE_RANKS), 1),
            "memory_GiB": round(at(tube["gamg_memory_MiB"], n) / 1024, 1),
            "assumption": "the actuator's GAMG converging in the tube's iteration counts, which it does not do "
                          "today (see fits.bending): the target of a mixed u-p formulation with a Schur "
                          "preconditioner, not a prediction of the code as it is"}
    return proj


def solve_cost(n: float, fit: dict, s2: float, notes: dict) -> dict:
    """MUMPS time and memory at n DOFs on 1-64 nodes like this one."""
    t2 = at(fit["mumps_time_s"], n)  # the series ran on 2 ranks = one node
    mem = at(fit["mumps_memory_MiB"], n) / 1024.0
    # MUMPS's summed memory grows with the ranks as p^b, measured from 2 to 8 ranks (bddc_study's
    # memory series, fem.petsc_options.MEMORY_FITS): on k nodes it is k^b times the one-node sum.
    # k nodes fit if each one's share is within the fraction of a node that linear = "auto" allows.
    b = MEMORY_FITS["mumps"][2]
    nodes = {}
    for k in (1, 2, 4, 8, 16, 32, 64, 128, 256):
        t = t2 / s2 ** math.log2(k)
        per_node = mem * k**b / k
        nodes[str(k)] = {"linear_s_per_solve": round(t, 1), "memory_GiB_per_node": round(per_node, 1),
                         "fits_in_memory": per_node <= AUTO_MEMORY_FRACTION * NODE_MEMORY_GIB,
                         "linear_h_total": round(t * notes["tangent_solves"] / 3600, 2)}
    fewest = next((int(k) for k, v in nodes.items() if v["fits_in_memory"]), None)
    return {"dofs": round(n), "solver": "mumps", "memory_GiB_total": round(mem, 1), "nodes": nodes,
            "fewest_nodes_that_fit": fewest,
            "assumptions": {**notes, "time_fit": f"linear_s = {fit['mumps_time_s']['c']:.3g} N^"
                                                 f"{fit['mumps_time_s']['p']:.2f} (2 ranks, measured "
                                                 f"{fit['mumps_time_s']['range_dofs']} DOFs)",
                            "memory_fit": f"MiB = {fit['mumps_memory_MiB']['c']:.3g} "
                                          f"N^{fit['mumps_memory_MiB']['p']:.2f}",
                            "nodes": f"{NODE_RANKS} ranks and {NODE_MEMORY_GIB:g} GiB per node; the sum over the "
                                     f"nodes k^{b:.3f} times one node's (measured on 2-8 ranks), spread evenly; it "
                                     f"fits within {AUTO_MEMORY_FRACTION:g} of a node, as linear = 'auto' asks",
                            "speedup": f"x{s2:.2f} per doubling of ranks, as measured from 1 to 2 ranks here"}}


def crossover(mumps: dict, gamg: dict) -> float | None:
    """The DOF count where the two time fits meet, if MUMPS grows faster."""
    if mumps["p"] <= gamg["p"]:
        return None
    return float((gamg["c"] / mumps["c"]) ** (1.0 / (mumps["p"] - gamg["p"])))


def figure(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    for family in sorted({r["family"] for r in rows}):
        for solver, mark in (("mumps", "o-"), ("gamg", "s--")):
            rs = [r for r in rows if r["family"] == family and r["solver"] == solver and "dofs" in r]
            if not rs:
                continue
            n = [r["dofs"] for r in rs]
            label = f"{family} {solver}"
            ax[0].loglog(n, [r["linear_s"] for r in rs], mark, label=label)
            ax[2].loglog(n, [max(r["solver_KiB_per_dof"], 0.1) for r in rs], mark, label=label)
            if solver == "gamg":
                ax[1].semilogx(n, [r["krylov_iterations"] for r in rs], mark, label=label)
    ax[0].set(xlabel="DOFs", ylabel="set-up + solve of one tangent [s] (2 ranks)")
    ax[1].set(xlabel="DOFs", ylabel="GAMG iterations to ||r|| <= 1e-8 ||b|| (limit 300)")
    ax[2].set(xlabel="DOFs", ylabel="solver memory per DOF [KiB]")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=120)
    plt.close(fig)


def summary_md(rows: list[dict], strong_rows: list[dict], proj: dict) -> str:
    lines = ["# Linear-solver scaling (results/scaling)", "", "One tangent solve per row, 2 ranks.", "",
             "| family | solver | DOFs | Krylov its | converged | set-up s | solve s | solver KiB/DOF |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if "dofs" not in r:
            lines.append(f"| {r['family']} | {r['solver']} | h {r['mesh_size_mm']} | failed: {r.get('error')} |"
                         " | | | |")
            continue
        lines.append(f"| {r['family']} | {r['solver']} | {r['dofs']:,} | {r['krylov_iterations']} | "
                     f"{r['converged']} | {r['setup_s']:.2f} | {r['solve_s']:.2f} | {r['solver_KiB_per_dof']:.2f} |")
    lines += ["", "## 1 against 2 ranks", "", "| family | solver | DOFs | 1 rank s | 2 ranks s | speed-up |",
              "| --- | --- | --- | --- | --- | --- |"]
    for r in strong_rows:
        ls = r["linear_s"]
        lines.append(f"| {r['family']} | {r['solver']} | {r['dofs']} | {ls.get(1)} | {ls.get(2)} | "
                     f"{r.get('speedup_linear')} |")
    lines += ["", "## Crossover", ""]
    for family, f in proj["fits"].items():
        c = f.get("crossover_dofs")
        lines.append(f"- {family}: " + (f"GAMG beats MUMPS above about {c:,.0f} DOFs (fitted)" if c else
                                         f.get("crossover_note", "the fits do not cross")))
    lines += ["", "## Projections (not measurements)", "", "See projection.json for every assumption."]
    for key in ("cuff_model_a_1mm", "actuator_1e7_dofs"):
        if key in proj:
            p = proj[key]
            lines.append(f"- {key}: {p['dofs']:,} DOFs, MUMPS {p['memory_GiB_total']} GiB in all, fits on "
                         f"{p['fewest_nodes_that_fit']} node(s) of {NODE_MEMORY_GIB:g} GiB")
    return "\n".join(lines) + "\n"


def write_projection(out: Path, rows: list[dict], strong_rows: list[dict], model_a: list[dict]) -> dict:
    """The projection of the records, with make scaling-large's rows in ``out`` if there are any:
    ``projection.json`` and ``summary.md``."""
    proj = projection(rows, strong_rows, model_a, large_mumps_rows(out))
    proj["model_a_meshes"] = model_a
    write_if_changed(out / "projection.json", json.dumps(proj, indent=1))
    write_if_changed(out / "summary.md", summary_md(rows, strong_rows, proj))
    return proj


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.scaling", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/scaling"))
    ap.add_argument("--np", type=int, default=2, help="ranks of the refinement series")
    ap.add_argument("--quick", action="store_true", help="two small tube sizes only (the pipeline's test)")
    ap.add_argument("--showcase", nargs="?", const="tube", choices=sorted(SHOWCASES),
                    help=f"only a showcase run: the tube at {SHOWCASE_MESH_MM} mm with GAMG (about 80 min; the "
                         f"default), the cuff chamber at {CUFF_SHOWCASE_MESH_MM} mm with BDDC to 120 mmHg, or the "
                         f"same at {CUFF_LARGE_MESH_MM} mm (cuff_large, about 2.4 h); each checkpoints and resumes "
                         "when run again")
    ap.add_argument("--project-only", action="store_true",
                    help="only the projection again, from the records in --out (after make scaling-large)")
    args = ap.parse_args(argv)
    if args.project_only:
        try:
            rows = json.loads((args.out / "linear_series.json").read_text())
            strong_rows = json.loads((args.out / "strong.json").read_text())
            model_a = json.loads((args.out / "projection.json").read_text()).get("model_a_meshes", [])
        except (OSError, ValueError) as exc:
            print(f"error: --project-only: {exc}; run make scaling first", file=sys.stderr)
            return 2
        write_projection(args.out, rows, strong_rows, model_a)
        print(f"wrote {args.out}/projection.json, summary.md")
        return 0
    if args.showcase:
        rec = showcase(args.out, args.np, args.showcase)
        print(json.dumps(rec))
        return 1 if "error" in rec else 0
    families = QUICK if args.quick else FAMILIES
    args.out.mkdir(parents=True, exist_ok=True)
    rows = series(families, args.out, args.np)
    strong_rows = strong(families, args.out)
    model_a = [] if args.quick else [probe(MODEL_A[0], h, "mumps", 1, args.out, mesh_only=True) for h in MODEL_A[1]]
    for name, data in (("linear_series.json", rows), ("strong.json", strong_rows)):
        (args.out / name).write_text(json.dumps(data, indent=1))
    write_projection(args.out, rows, strong_rows, model_a)
    figure(rows, args.out)
    failed = [r for r in rows + model_a if "error" in r]
    for r in failed:
        print(f"error: {r['scene_file']} at {r['mesh_size_mm']} mm ({r['solver']}): {r['error']}", file=sys.stderr)
    print(f"wrote {args.out}/linear_series.json, strong.json, projection.json, summary.md, scaling.png")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
