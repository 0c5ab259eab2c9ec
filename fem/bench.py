"""``make bench``: cost and accuracy of the verification scenes per fidelity and rank count.

Each configuration runs as its own ``mpirun -n R python -m fem run`` process (so wall times
include start-up and JIT as a user sees them; the per-phase split is in each sidecar), and
its record goes to ``results/bench/core.json``:
    scene, fidelity, ranks, dofs, wall_s, solve_s, newton_iterations, steps, error_rel.
error_rel is the largest relative error of the inner radius against the 1D radial solution
of the same energy over all load steps.  ``results/bench/stability.json``: what following the
tangent's eigenvalues costs against plain load stepping on the same scenes, run in the same
invocation (``stability_cost``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .launch import failure_line, run_fem

SCENES = ["tube_neohooke", "tube_yeoh", "tube_fiber", "sphere_neohooke"]
# The stability monitor's cost: each scene with [solver] stability_eigenvalues = 0 (the baseline,
# plain load stepping) and = 2, in the same invocation; the same steps, so the ratio is like for like.
STABILITY_SCENES = ["tube_neohooke", "sphere_volume", "sphere_pressure_limit"]
BOUNDS = {"fast": 5e-3, "accurate": 5e-4}  # the solver-core issue's tube bounds


def run_one(scene: str, fidelity: str, ranks: int, out: Path) -> dict:
    proc = run_fem("run", f"cases/{scene}.toml", "--fidelity", fidelity, "--out", str(out), "--no-render",
                   "--no-fields", "--quiet", ranks=ranks)
    if proc.returncode != 0:
        return {"scene": scene, "fidelity": fidelity, "ranks": ranks, "status": "failed",
                "message": failure_line(proc.stderr)}
    side = json.loads((out / "sidecar.json").read_text())
    return {
        "scene": scene, "fidelity": fidelity, "ranks": ranks, "status": side["status"],
        "dofs": side["mesh"]["dofs"], "cells": side["mesh"]["cells"], "mesh_size_mm": side["mesh"]["mesh_size_mm"],
        "wall_s": round(side["wall_s"]["total_s"], 3), "solve_s": round(side["wall_s"]["solve_s"], 3),
        # the part of wall_s spent compiling kernels the JIT cache did not hold (fem.jit.compiled)
        "jit_compile_s": round(side["wall_s"].get("jit_compile_s", 0.0), 3),
        "assemble_s": round(side["wall_s"]["assemble_s"], 3),
        "linear_solve_s": round(side["wall_s"]["linear_solve_s"], 3),
        "newton_iterations": side["newton_iterations_total"], "steps": side["steps"],
        "failed_steps": side["failed_steps"], "error_rel": side["error_rel_max"],
        "bound_rel": BOUNDS.get(fidelity), "within_bound": side["error_rel_max"] <= BOUNDS.get(fidelity, 1.0),
    }


def _solve_wo_compile(rec: dict) -> float:
    return rec["solve_s"] - rec.get("jit_compile_solve_s", 0.0)


def stability_cost(out: Path) -> list[dict]:
    """results/bench/stability.json: wall and solve time of each STABILITY_SCENES scene without
    and with the tangent's eigenvalues (fem.stability), on 1 rank, and their ratio."""
    rows = []
    for scene in STABILITY_SCENES:
        rec: dict = {"scene": scene, "fidelity": "fast", "ranks": 1}
        for n in (0, 2):
            variant = out / "scenes" / f"{scene}-eig{n}.toml"
            variant.parent.mkdir(parents=True, exist_ok=True)
            variant.write_text(f'[scene]\nextends = "{(Path("cases") / f"{scene}.toml").resolve()}"\n'
                               f'name = "{scene}-eig{n}"\n[solver]\nstability_eigenvalues = {n}\n')
            run = out / "runs" / f"{scene}-eig{n}"
            proc = run_fem("run", str(variant), "--out", str(run), "--no-render", "--no-fields", "--quiet")
            if proc.returncode not in (0, 3):
                rec[f"eig{n}"] = {"status": "failed", "message": failure_line(proc.stderr)}
                continue
            side = json.loads((run / "sidecar.json").read_text())
            rec[f"eig{n}"] = {"status": side["status"], "steps": side["steps"], "dofs": side["mesh"]["dofs"],
                              "wall_s": round(side["wall_s"]["total_s"], 3),
                              "solve_s": round(side["wall_s"]["solve_s"], 3),
                              # the compiles of forms first built in the solve (fem.run)
                              "jit_compile_solve_s": round(side["wall_s"].get("jit_compile_solve_s", 0.0), 3),
                              "eigen_s": round((side.get("stability") or {}).get("eigen_s", 0.0), 3)}
        if all("solve_s" in rec.get(k, {}) for k in ("eig0", "eig2")):
            # without compiling: on a cold cache the solve's own compiles would enter the ratio
            rec["solve_ratio"] = round(_solve_wo_compile(rec["eig2"]) / _solve_wo_compile(rec["eig0"]), 3)
            rec["same_steps"] = rec["eig2"]["steps"] == rec["eig0"]["steps"]
        print(json.dumps(rec), flush=True)
        rows.append(rec)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fem.bench")
    ap.add_argument("--np", type=int, default=2, help="the parallel rank count besides 1")
    ap.add_argument("--scenes", nargs="*", default=SCENES)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    args = ap.parse_args(argv)
    records = []
    for scene in args.scenes:
        for fidelity in ("fast", "accurate"):
            for ranks in sorted({1, args.np}):
                rec = run_one(scene, fidelity, ranks, args.out / "runs" / f"{scene}-{fidelity}-np{ranks}")
                print(json.dumps(rec), flush=True)
                records.append(rec)
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = args.out / "core.json.partial"
    tmp.write_text(json.dumps(records, indent=1))
    tmp.rename(args.out / "core.json")
    print(f"wrote {args.out / 'core.json'}")
    if args.scenes == SCENES:
        cost = stability_cost(args.out / "stability")
        (args.out / "stability.json").write_text(json.dumps(cost, indent=1))
        print(f"wrote {args.out / 'stability.json'}")
    return 0 if all(r["status"] == "completed" and r["within_bound"] for r in records) else 1


if __name__ == "__main__":
    sys.exit(main())
