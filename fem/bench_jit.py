"""``make bench`` (compiler flags): what ``fem.jit``'s flags buy, against dolfinx's own, in one invocation.

Two parts, both written to ``results/bench/jit.json`` (and a table, ``jit.md``):

* **kernels**: on each scene of ``KERNEL_SCENES`` at its fast mesh, in this process (1 rank), the
  tangent and the residual are compiled twice, with dolfinx's ``-O2 -g0`` (the baseline) and with
  ``fem.jit.COMPILE_ARGS``, and each is assembled ``REPEATS`` times at the same deformed state.
  Recorded: the fastest assembly of each, their ratio, and the largest relative difference
  between the two builds' matrices and vectors (the flags must not change a result);
* **runs**: the default case at its fast fidelity on ``--np`` ranks, once with
  ``SPA_JIT_COMPILE_ARGS`` set to the baseline and once with the project's flags; the ratio of
  their stepping times (``solve_s``: the JIT compilation is in ``setup_s``, outside it), with the
  Newton iterations and p180 of both: the accepted steps and their iterations must be the same.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from .launch import ROOT, failure_line, run_fem

BASELINE = ("-O2", "-g0")  # dolfinx 0.5's default cffi_extra_compile_args
KERNEL_SCENES = ("bending/8-10-16_dragon_skin_10_free", "cuff/chamber_a10", "tube_yeoh")
RUN_CASE = "bending/8-10-16_dragon_skin_10_free"
REPEATS = 6


def deformed_mechanics(case: str, fidelity: str = "fast") -> tuple[Any, Any]:
    """(the Mechanics, the fidelity) of ``case`` at its ``fidelity`` on this rank alone, at load t =
    0.2 and a smooth displacement of a few per cent strain (mm): a state where every law is
    nonlinear and the follower pressure acts."""
    import numpy as np
    from mpi4py import MPI

    from geometry import create_mesh
    from materials.resolve import resolve_material

    from .problem import build_mechanics
    from .scene import load_scene

    scene = load_scene(str(ROOT / "cases" / f"{case}.toml"))
    fid = scene.fidelity(fidelity)
    materials = {name: resolve_material(name, m) for name, m in scene.materials.items()}
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.mesh_geometry(fid), fid.mesh_size_mm,
                                     fid.geometry_order, MPI.COMM_SELF, refine=fid.refine, cell=fid.cell)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags, materials)
    mech.set_load(0.2)
    mech.u.interpolate(lambda x: np.vstack([-2e-3 * x[0] * x[1], 1e-3 * x[0] ** 2, 5e-4 * x[0] * x[2]]))
    mech.u.x.scatter_forward()
    return mech, fid


def kernel_record(case: str, repeats: int = REPEATS, fidelity: str = "fast") -> dict[str, Any]:
    """Assembly times of the tangent and the residual of ``case`` (its ``fidelity``'s mesh and
    element, 1 rank), baseline flags against the project's, at one deformed state (module docstring)."""
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc
    from petsc4py import PETSc

    from .jit import compile_args

    mech, fid = deformed_mechanics(case, fidelity)
    mesh = mech.mesh
    rec: dict[str, Any] = {"case": case, "dofs": mech.dofs, "cells": mesh.topology.index_map(3).size_local,
                           "element": mech.element, "quadrature_degree": fid.quadrature_degree}
    built = {}
    for name, flags in (("baseline", list(BASELINE)), ("project", compile_args())):
        jit = {"cffi_extra_compile_args": flags}
        t0 = time.perf_counter()
        dR, R = fem.form(mech.dR, jit_params=jit), fem.form(mech.R, jit_params=jit)
        compile_s = time.perf_counter() - t0
        A, b = fpetsc.create_matrix(dR), fpetsc.create_vector(R)
        tK, tR = [], []
        for _ in range(repeats):
            A.zeroEntries()
            t0 = time.perf_counter()
            fpetsc.assemble_matrix(A, dR, mech.bcs)
            A.assemble()
            tK.append(time.perf_counter() - t0)
            with b.localForm() as bl:
                bl.set(0.0)
            t0 = time.perf_counter()
            fpetsc.assemble_vector(b, R)
            tR.append(time.perf_counter() - t0)
        built[name] = (A, b)
        rec[name] = {"flags": " ".join(flags), "compile_s": round(compile_s, 2),
                     "tangent_s": round(min(tK), 5), "residual_s": round(min(tR), 5)}
    (A0, b0), (A1, b1) = built["baseline"], built["project"]
    A1.axpy(-1.0, A0)
    b1.axpy(-1.0, b0)
    rec["tangent_speedup"] = round(rec["baseline"]["tangent_s"] / rec["project"]["tangent_s"], 3)
    rec["residual_speedup"] = round(rec["baseline"]["residual_s"] / rec["project"]["residual_s"], 3)
    rec["tangent_diff_rel"] = A1.norm(PETSc.NormType.FROBENIUS) / A0.norm(PETSc.NormType.FROBENIUS)
    rec["residual_diff_rel"] = b1.norm() / b0.norm()
    return rec


def run_pair(np_: int, out: Path) -> dict[str, Any]:
    """The default case, fast, on ``np_`` ranks: baseline flags, then the project's (module docstring)."""
    from studies.cases import key_number

    from .jit import COMPILE_ARGS

    rec: dict[str, Any] = {"case": RUN_CASE, "fidelity": "fast", "ranks": np_}
    for name, flags in (("baseline", BASELINE), ("project", COMPILE_ARGS)):
        folder = out / "runs" / f"jit-{name}"
        proc = run_fem("run", str(ROOT / "cases" / f"{RUN_CASE}.toml"), "--fidelity", "fast", "--out", str(folder),
                       "--no-render", "--no-fields", "--quiet", ranks=np_,
                       env={"SPA_JIT_COMPILE_ARGS": " ".join(flags)})
        if proc.returncode not in (0, 3):
            rec[name] = {"status": "failed", "message": failure_line(proc.stderr)}
            continue
        side = json.loads((folder / "sidecar.json").read_text())
        steps = json.loads((folder / "history.json").read_text())["steps"]
        rec[name] = {"flags": side["versions"]["jit_compile_args"], "status": side["status"],
                     "accepted": [(s["t"], s["newton_iterations"]) for s in steps],
                     "failed_steps": side["failed_steps"],
                     "dofs": side["mesh"]["dofs"], "newton_iterations": side["newton_iterations_total"],
                     "p180_kPa": key_number(RUN_CASE, steps), "total_s": round(side["wall_s"]["total_s"], 2),
                     "setup_s": round(side["wall_s"]["setup_s"], 2), "solve_s": round(side["wall_s"]["solve_s"], 2),
                     "assemble_s": round(side["wall_s"]["assemble_s"], 2),
                     "linear_solve_s": round(side["wall_s"]["linear_solve_s"], 2)}
    if all("solve_s" in rec.get(k, {}) for k in ("baseline", "project")):
        b, q = rec["baseline"], rec["project"]
        rec["solve_ratio"] = round(q["solve_s"] / b["solve_s"], 3)
        rec["assemble_ratio"] = round(q["assemble_s"] / b["assemble_s"], 3)
        # The same accepted steps with the same Newton iterations each.  The totals may differ by a
        # few: a failed attempt's count (where the residual first grows past its bound) is decided
        # at round-off, and the 2-rank MUMPS factorization is not bitwise reproducible.
        rec["same_path"] = len(b["accepted"]) == len(q["accepted"]) and all(
            abs(x[0] - y[0]) <= 1e-12 and x[1] == y[1] for x, y in zip(b.pop("accepted"), q.pop("accepted")))
        if b["p180_kPa"] and q["p180_kPa"]:
            rec["p180_diff_rel"] = abs(q["p180_kPa"] / b["p180_kPa"] - 1.0)
    return rec


def table(kernels: list[dict], run: dict) -> str:
    lines = ["# JIT flags: dolfinx's -O2 -g0 against fem.jit's (results/bench/jit.json)", "",
             "| case | DOFs | tangent s (baseline / project) | x | residual s | x | difference K / R |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for k in kernels:
        b, p = k["baseline"], k["project"]
        lines.append(f"| {k['case']} | {k['dofs']:,} | {b['tangent_s']:.4f} / {p['tangent_s']:.4f} | "
                     f"{k['tangent_speedup']:.2f} | {b['residual_s']:.4f} / {p['residual_s']:.4f} | "
                     f"{k['residual_speedup']:.2f} | {k['tangent_diff_rel']:.1e} / {k['residual_diff_rel']:.1e} |")
    if "p180_diff_rel" in run:
        b, p = run["baseline"], run["project"]
        lines += ["", f"{run['case']} fast on {run['ranks']} rank(s): stepping {b['solve_s']} s -> {p['solve_s']} s "
                  f"(x {run['solve_ratio']}), assembly {b['assemble_s']} -> {p['assemble_s']} s, Newton "
                  f"{b['newton_iterations']} / {p['newton_iterations']}, p180 {b['p180_kPa']:.4f} / "
                  f"{p['p180_kPa']:.4f} kPa"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fem.bench_jit")
    ap.add_argument("--np", type=int, default=2, help="ranks of the run pair")
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--no-runs", action="store_true", help="the kernels only")
    args = ap.parse_args(argv)
    kernels = []
    for case in KERNEL_SCENES:
        kernels.append(kernel_record(case))
        print(json.dumps(kernels[-1]), flush=True)
    run = {} if args.no_runs else run_pair(args.np, args.out)
    if run:
        print(json.dumps(run), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = args.out / "jit.json.partial"
    tmp.write_text(json.dumps({"kernels": kernels, "run": run}, indent=1))
    tmp.rename(args.out / "jit.json")
    (args.out / "jit.md").write_text(table(kernels, run))
    print(f"wrote {args.out / 'jit.json'}")
    same = all(k["tangent_diff_rel"] < 1e-12 and k["residual_diff_rel"] < 1e-12 for k in kernels)
    return 0 if same and (not run or run.get("same_path")) else 1


if __name__ == "__main__":
    sys.exit(main())
